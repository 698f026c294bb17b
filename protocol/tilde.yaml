# The Tilde wire protocol: the one definition.
#
# tools/gen_protocol.py renders this file into
#   firmware/common/protocol/messages.gen.hpp   (C++17, no Arduino headers)
#   sdk/tilde_sdk/protocol/messages.py          (Python)
#   docs/protocol.md                            (reference)
# and `make check-generated` fails when any of them is stale.
#
# The schema hash (CRC-32 of the canonical wire-relevant content: names, ids,
# types, counts, units, enum values, param ranges; not the docs) is compiled into
# both sides and exchanged in HELLO/INFO. Any change that matters on the wire
# changes the hash.

protocol_version: 1
max_payload: 120          # bytes; frames with a longer payload are rejected whole
twin_baud: 2000000        # the TeleHand-DeltaHand UART (8N1); both boards take it from here

frame:
  doc: >
    A frame is header + payload + CRC, COBS-encoded and terminated by one 0x00.
    All multi-byte fields are little-endian and explicitly packed (never a struct cast).
  crc: CRC-16/CCITT-FALSE   # poly 0x1021, init 0xFFFF, no reflection, xorout 0; check("123456789") = 0x29B1
  header:
    - {name: version, type: u8, doc: "protocol_version of the sender"}
    - {name: msg_id, type: u8, doc: "message id, see the tables below"}
    - {name: seq, type: u16, doc: "per-sender, per-port sequence number; wraps at 65536; a reply carries its request's in request_seq"}
  trailer:
    - {name: crc, type: u16, doc: "CRC-16/CCITT-FALSE over header and payload"}

enums:
  BoardKind:
    type: u8
    doc: Which board sent INFO.
    values:
      - {name: UNKNOWN, value: 0}
      - {name: DELTAHAND, value: 1, doc: "Feather M0 driving 12 actuators"}
      - {name: TELEHAND, value: 2, doc: "Mega 2560 reading 12 sliders"}
      - {name: VIRTUAL_DELTAHAND, value: 3, doc: "host build of the DeltaHand firmware with a plant model"}
      - {name: VIRTUAL_TELEHAND, value: 4, doc: "the real TeleHand image running in simavr"}

  Mode:
    type: u8
    doc: Control mode of the DeltaHand (the TeleHand reports IDLE or TWIN).
    values:
      - {name: IDLE, value: 0, doc: "motors off (coast)"}
      - {name: POSITION, value: 1, doc: "PID to targets from the host"}
      - {name: TWIN, value: 2, doc: "PID to targets from the TeleHand on the twin UART"}
      - {name: ESTOP, value: 3, doc: "motors cut at once; leave with SET_MODE IDLE after clearing faults"}

  Error:
    type: u8
    doc: NACK error codes.
    values:
      - {name: NONE, value: 0}
      - {name: UNKNOWN_MESSAGE, value: 1, doc: "the board does not serve this id (it is in the schema: ids outside it are decoder rejections). detail: the id"}
      - {name: BAD_LENGTH, value: 2, doc: "reserved, never sent: a payload length wrong for its id is a decoder rejection (counted in err_length, no reply)"}
      - {name: UNKNOWN_PARAM, value: 3, doc: "no such CONFIG parameter on this board (another board's included). detail: the parameter id"}
      - {name: BAD_INDEX, value: 4, doc: "the index does not fit the parameter (0 only, or 0-11 per joint). detail: the index"}
      - {name: OUT_OF_RANGE, value: 5, doc: "value outside the parameter's limits. detail: the parameter, or the parameter it is limited by"}
      - {name: READ_ONLY, value: 6, doc: "parameter cannot be written (no parameter is read-only in this version)"}
      - {name: BAD_MODE, value: 7, doc: "not allowed in the current mode. detail: the parameter (CONFIG_SET), the mode asked for (SET_MODE) or the action (CONFIG_STORE)"}
      - {name: FAULT_ACTIVE, value: 8, doc: "a latched fault must be cleared first (SET_MODE IDLE out of ESTOP). detail: the mode asked for"}
      - {name: STORAGE, value: 9, doc: "EEPROM/flash write or verify failed, or LOAD found no valid record. detail: 0"}
      - {name: BUSY, value: 10, doc: "try again later (SET_MODE POSITION/TWIN before the first control step). detail: the mode asked for"}
      - {name: BAD_VALUE, value: 11, doc: "a field holds a value its enum does not define (detail: that value), or a parameter value outside its allowed values, or a TeleHand joint map that is not a permutation (detail: the parameter)"}

  FaultCode:
    type: u8
    doc: Fault reasons, in FAULT messages and as bits (1 << value) in fault_flags.
    values:
      - {name: NONE, value: 0}
      - {name: WATCHDOG, value: 1, doc: "no valid target within the watchdog time"}
      - {name: STALL, value: 2, doc: "effort saturated without motion; that motor is off"}
      - {name: ADC_RANGE, value: 3, doc: "a position reading is outside its valid range"}
      - {name: ADC_TIMEOUT, value: 4, doc: "an ADC stopped answering"}
      - {name: I2C_ERROR, value: 5, doc: "an I2C transfer failed (the DeltaHand reports a failing motor board as MOTOR_BOARD_LOST)"}
      - {name: ESTOP, value: 6, doc: "emergency stop requested"}
      - {name: LOOP_OVERRUN, value: 7, doc: "the control loop missed its deadline"}
      - {name: CALIBRATION_DEFAULTS, value: 8, doc: "stored calibration missing or corrupt; safe defaults in use"}
      - {name: TWIN_LINK_LOST, value: 9, doc: "no frame from the twin in watchdog time"}
      - {name: MOTOR_BOARD_LOST, value: 10, doc: "a motor board stopped answering or came back reset; every motor is off until it is set up again. detail = I2C address + 256 * MODE1 read back (0 if none) + 65536 * I2C status (0 if it answered)"}

  ConfigAction:
    type: u8
    doc: What CONFIG_STORE does.
    values:
      - {name: SAVE, value: 0, doc: "write the current configuration to non-volatile storage"}
      - {name: LOAD, value: 1, doc: "reload the stored configuration"}
      - {name: DEFAULTS, value: 2, doc: "restore defaults (not stored until SAVE)"}

  Port:
    type: u8
    doc: Which link a STATS report is about.
    values:
      - {name: HOST, value: 0, doc: "USB serial to the PC"}
      - {name: TWIN, value: 1, doc: "the UART between TeleHand and DeltaHand"}

bitfields:
  Capability:
    type: u32
    doc: Capability bits in INFO.
    bits:
      - {name: JOINT_STATE, bit: 0, doc: "streams JOINT_STATE"}
      - {name: SLIDERS, bit: 1, doc: "streams SLIDERS"}
      - {name: TWIN_SOURCE, bit: 2, doc: "can send twin targets on its twin UART"}
      - {name: TWIN_SINK, bit: 3, doc: "can follow twin targets from its twin UART"}
      - {name: PERSISTENT_CONFIG, bit: 4, doc: "CONFIG_STORE SAVE survives a reset"}
      - {name: VIRTUAL, bit: 5, doc: "a simulated board"}

  Status:
    type: u16
    doc: Status bits in INFO and STATS.
    bits:
      - {name: CALIBRATION_DEFAULTS, bit: 0, doc: "stored calibration was missing or corrupt"}
      - {name: TWIN_ENABLED, bit: 1, doc: "twin forwarding/following is on"}
      - {name: FAULT_LATCHED, bit: 2, doc: "a fault is latched; see fault_flags"}
      - {name: CONFIG_DIRTY, bit: 3, doc: "configuration differs from the stored copy"}

# Every message has a fixed payload size, so a frame's length is checked against its id.
# dir: h2d (host to device), d2h (device to host), t2d (TeleHand to DeltaHand on the twin UART).
messages:
  - name: HELLO
    id: 0x01
    dir: [h2d]
    doc: Opens a session; the board answers INFO.
    fields:
      - {name: host_protocol_version, type: u8, doc: "the host's protocol_version"}
      - {name: host_schema_hash, type: u32, doc: "the host's schema hash"}

  - name: INFO
    id: 0x02
    dir: [d2h]
    doc: >
      Who the board is. Sent in answer to HELLO. request_seq to schema_hash keep their
      place in later schemas: a host reads the hash whatever the length of a board's INFO,
      and refuses another schema by name.
    fields:
      - {name: request_seq, type: u16, doc: "seq of the request this answers (HELLO / PING / CONFIG_GET or CONFIG_SET / STATS_GET)"}
      - {name: board_kind, type: u8, enum: BoardKind}
      - {name: fw_major, type: u8}
      - {name: fw_minor, type: u8}
      - {name: fw_patch, type: u8}
      - {name: protocol_version, type: u8}
      - {name: schema_hash, type: u32}
      - {name: board_uid, type: u8, count: 16, doc: "unique board id (SAMD21 serial, or a random id kept in EEPROM)"}
      - {name: capabilities, type: u32, bitfield: Capability}
      - {name: status, type: u16, bitfield: Status}
      - {name: n_joints, type: u8, doc: "joints or sliders on this board (12)"}

  - name: PING
    id: 0x03
    dir: [h2d]
    doc: Latency and clock sync probe; the board answers PONG at once.
    fields:
      - {name: token, type: u32, doc: "chosen by the host, echoed"}
      - {name: host_time_us, type: u64, unit: us, doc: "host clock at send, echoed"}

  - name: PONG
    id: 0x04
    dir: [d2h]
    doc: Answer to PING, with the MCU clock at receipt and at send.
    fields:
      - {name: request_seq, type: u16, doc: "seq of the request this answers (HELLO / PING / CONFIG_GET or CONFIG_SET / STATS_GET)"}
      - {name: token, type: u32}
      - {name: host_time_us, type: u64, unit: us}
      - {name: mcu_rx_us, type: u32, unit: us, doc: "MCU clock when PING was decoded"}
      - {name: mcu_tx_us, type: u32, unit: us, doc: "MCU clock when PONG was queued"}

  - name: SET_TARGETS
    id: 0x10
    dir: [h2d, t2d]
    doc: >
      Twelve joint targets. From the host in POSITION mode; from the TeleHand on the
      twin UART in TWIN mode. The DeltaHand clamps them to its limits and slew rate.
    fields:
      - {name: target_um, type: i16, count: 12, unit: um, doc: "actuator positions, 0 to 20000 over the stroke, joint order; clamped, never refused"}

  - name: JOINT_STATE
    id: 0x11
    dir: [d2h]
    doc: The DeltaHand's measured state, streamed on the host port at STATE_HZ (see Behaviour, Streams).
    fields:
      - {name: mcu_time_us, type: u32, unit: us}
      - {name: position_um, type: i16, count: 12, unit: um}
      - {name: target_um, type: i16, count: 12, unit: um, doc: "the commanded target after limits and slew; in IDLE and ESTOP nothing is driven and it holds the last commanded target (TARGET_MIN_UM after boot), not the position"}
      - {name: effort, type: i16, count: 12, unit: permille, doc: "signed motor command, -1000 to 1000 of full PWM"}
      - {name: mode, type: u8, enum: Mode}
      - {name: fault_flags, type: u16, doc: "bit (1 << FaultCode) per latched fault"}

  - name: SLIDERS
    id: 0x12
    dir: [d2h]
    doc: The TeleHand's sliders, streamed on the host port at SLIDERS_HZ (SLIDERS_TWIN_HZ while twin forwarding is on).
    fields:
      - {name: mcu_time_us, type: u32, unit: us, doc: "time of the scan these values come from"}
      - {name: raw, type: u16, count: 12, unit: counts, doc: "filtered ADC counts, slider order"}
      - {name: joint_um, type: i16, count: 12, unit: um, doc: "calibrated joint values, joint order (index map applied)"}
      - {name: status, type: u16, bitfield: Status}

  - name: SET_MODE
    id: 0x20
    dir: [h2d]
    doc: Changes mode; ACK or NACK.
    fields:
      - {name: mode, type: u8, enum: Mode}

  - name: CONFIG_GET
    id: 0x21
    dir: [h2d]
    doc: Reads one parameter; the board answers CONFIG_VALUE or NACK.
    fields:
      - {name: param, type: u16, doc: "parameter id, see Parameters"}
      - {name: index, type: u8, doc: "joint/channel index for per-joint parameters, else 0"}

  - name: CONFIG_SET
    id: 0x22
    dir: [h2d]
    doc: Writes one parameter; the board answers CONFIG_VALUE with the value now in force, or NACK.
    fields:
      - {name: param, type: u16}
      - {name: index, type: u8}
      - {name: value, type: i32}

  - name: CONFIG_VALUE
    id: 0x23
    dir: [d2h]
    doc: One parameter's value.
    fields:
      - {name: request_seq, type: u16, doc: "seq of the request this answers (HELLO / PING / CONFIG_GET or CONFIG_SET / STATS_GET)"}
      - {name: param, type: u16}
      - {name: index, type: u8}
      - {name: value, type: i32}

  - name: CONFIG_STORE
    id: 0x24
    dir: [h2d]
    doc: Saves, reloads or resets the configuration; ACK or NACK.
    fields:
      - {name: action, type: u8, enum: ConfigAction}

  - name: ACK
    id: 0x30
    dir: [d2h]
    doc: A request succeeded.
    fields:
      - {name: request_id, type: u8, doc: "id of the request"}
      - {name: request_seq, type: u16, doc: "seq of the request"}

  - name: NACK
    id: 0x31
    dir: [d2h]
    doc: A request failed, with a precise reason.
    fields:
      - {name: request_id, type: u8, doc: "id of the request"}
      - {name: request_seq, type: u16, doc: "seq of the request"}
      - {name: error, type: u8, enum: Error}
      - {name: detail, type: u16, doc: "the parameter id, field index or limit involved, else 0"}

  - name: STATS_GET
    id: 0x32
    dir: [h2d]
    doc: Asks for STATS of one port.
    fields:
      - {name: port, type: u8, enum: Port}

  - name: STATS
    id: 0x33
    dir: [d2h]
    doc: Link counters of one port, and loop timing.
    fields:
      - {name: request_seq, type: u16, doc: "seq of the request this answers (HELLO / PING / CONFIG_GET or CONFIG_SET / STATS_GET)"}
      - {name: port, type: u8, enum: Port}
      - {name: uptime_us, type: u32, unit: us}
      - {name: rx_bytes, type: u32, unit: bytes}
      - {name: rx_frames, type: u32, doc: "valid frames received"}
      - {name: rx_lost, type: u32, unit: bytes, doc: "bytes lost before decoding (UART overrun or framing error, full receive buffer)"}
      - {name: tx_frames, type: u32}
      - {name: tx_dropped, type: u32, doc: "frames dropped because the transmit queue was full"}
      - {name: err_short, type: u32, doc: "frames shorter than header + CRC"}
      - {name: err_too_long, type: u32, doc: "frames longer than the maximum, rejected whole"}
      - {name: err_cobs, type: u32, doc: "malformed COBS"}
      - {name: err_crc, type: u32}
      - {name: err_version, type: u32}
      - {name: err_unknown_id, type: u32}
      - {name: err_length, type: u32, doc: "payload length wrong for the id"}
      - {name: loop_hz, type: u16, unit: Hz, doc: "main (control or sampling) loop rate"}
      - {name: loop_jitter_us, type: u16, unit: us, doc: "worst period deviation since the last STATS"}
      - {name: loop_overruns, type: u32}
      - {name: idle_permille, type: u16, unit: permille, doc: "share of time the main loop was idle"}
      - {name: status, type: u16, bitfield: Status}

  - name: FAULT
    id: 0x40
    dir: [d2h]
    doc: Sent when a fault is raised.
    fields:
      - {name: mcu_time_us, type: u32, unit: us}
      - {name: fault, type: u8, enum: FaultCode}
      - {name: joint, type: u8, doc: "joint involved, or 255 for none"}
      - {name: detail, type: i32, doc: "reading or time involved, fault-specific"}
      - {name: fault_flags, type: u16, doc: "all latched faults, bit (1 << FaultCode)"}

  - name: FAULT_CLEAR
    id: 0x41
    dir: [h2d]
    doc: Clears latched faults (bit per FaultCode); ACK or NACK.
    fields:
      - {name: mask, type: u16}

# CONFIG parameters. Values travel as i32 in the unit given; limits are enforced on
# the board and checked by the SDK before sending. per_joint parameters take an index.
# write_modes: the modes a CONFIG_SET may write it in (default: every mode); outside them
# the answer is NACK BAD_MODE before any other check. limited_by: the parameters a value
# is checked against after the range; a failure is NACK OUT_OF_RANGE whose detail names
# the limiting parameter. values: the only values allowed in the range (else BAD_VALUE).
params:
  - {name: STATE_HZ, id: 1, boards: [deltahand], min: 0, max: 1000, default: 250, unit: Hz, limited_by: [CONTROL_HZ], doc: "JOINT_STATE stream rate, at most CONTROL_HZ (a frame follows a control step); 0 stops the stream"}
  - {name: CONTROL_HZ, id: 21, boards: [deltahand], min: 20, max: 500, default: 250, unit: Hz, write_modes: [IDLE], limited_by: [I2C_KHZ, STATE_HZ], doc: "fixed control loop rate; one I2C cycle (12 ADC reads, the changed motor registers, the motor boards' health check) must fit its period by the bus-time model"}
  - {name: I2C_KHZ, id: 22, boards: [deltahand], min: 100, max: 400, default: 400, unit: kHz, write_modes: [IDLE], limited_by: [CONTROL_HZ], doc: "I2C clock (the ADS1015 allows 400 kHz at most outside high-speed mode)"}
  - {name: SLIDERS_HZ, id: 5, boards: [telehand], min: 0, max: 2500, default: 1000, unit: Hz, limited_by: [SCAN_HZ], doc: "SLIDERS stream rate, at most SCAN_HZ; 0 stops the stream"}
  - {name: SLIDERS_TWIN_HZ, id: 6, boards: [telehand], min: 0, max: 2500, default: 500, unit: Hz, limited_by: [SCAN_HZ], doc: "SLIDERS stream rate while twin forwarding is on (at 16 MHz the Mega cannot build 1 kHz of both streams), at most SCAN_HZ"}
  - {name: TWIN_ENABLE, id: 2, boards: [deltahand, telehand], min: 0, max: 1, default: 0, doc: "TeleHand: forward SET_TARGETS on the twin UART; DeltaHand: accept them (enter TWIN mode)"}
  - {name: TWIN_HZ, id: 3, boards: [telehand], min: 10, max: 2500, default: 1000, unit: Hz, limited_by: [SCAN_HZ], doc: "twin forwarding rate, at most SCAN_HZ"}
  - {name: HOST_BAUD, id: 4, boards: [telehand], min: 9600, max: 2000000, default: 1000000, unit: baud, doc: "host link (UART0) baud rate; stored with CONFIG_STORE SAVE and applied at the next reset"}
  - {name: KP, id: 10, boards: [deltahand], per_joint: true, min: 0, max: 100000, default: 3000, unit: "permille/mm", doc: "proportional gain (tuned on the virtual DeltaHand's plant; the reference used 400)"}
  - {name: KI, id: 11, boards: [deltahand], per_joint: true, min: 0, max: 100000, default: 2000, unit: "permille/(mm*s)", doc: "integral gain"}
  - {name: KD, id: 12, boards: [deltahand], per_joint: true, min: 0, max: 100000, default: 0, unit: "permille*s/mm/1000", doc: "derivative gain (on measurement)"}
  - {name: DEADBAND_UM, id: 13, boards: [deltahand], per_joint: true, min: 0, max: 2000, default: 20, unit: um, doc: "position error below which the output is zero"}
  - {name: MAX_EFFORT, id: 14, boards: [deltahand], per_joint: true, min: 0, max: 1000, default: 1000, unit: permille, doc: "output limit"}
  - {name: TARGET_MIN_UM, id: 15, boards: [deltahand], per_joint: true, min: 0, max: 20000, default: 1000, unit: um, write_modes: [IDLE], limited_by: [TARGET_MAX_UM], doc: "lowest allowed target"}
  - {name: TARGET_MAX_UM, id: 16, boards: [deltahand], per_joint: true, min: 0, max: 20000, default: 19000, unit: um, write_modes: [IDLE], limited_by: [TARGET_MIN_UM], doc: "highest allowed target"}
  - {name: SLEW_UM_PER_S, id: 17, boards: [deltahand], min: 100, max: 200000, default: 50000, unit: um/s, doc: "target slew-rate limit"}
  - {name: WATCHDOG_MS, id: 18, boards: [deltahand], min: 10, max: 10000, default: 200, unit: ms, doc: "command watchdog time"}
  - {name: WATCHDOG_ACTION, id: 19, boards: [deltahand], min: 0, max: 1, default: 0, doc: "0 = hold position, 1 = stop motors"}
  - {name: STALL_MS, id: 20, boards: [deltahand], min: 10, max: 10000, default: 500, unit: ms, doc: "saturated effort without motion for this long is a stall"}
  - {name: STALL_EFFORT, id: 23, boards: [deltahand], min: 100, max: 1000, default: 900, unit: permille, doc: "effort (or MAX_EFFORT, if lower) at or above which a joint counts as saturated"}
  - {name: STALL_MOTION_UM, id: 24, boards: [deltahand], min: 10, max: 5000, default: 200, unit: um, doc: "a saturated joint that moves less than this in STALL_MS is stalled"}
  - {name: KFF, id: 25, boards: [deltahand], per_joint: true, min: 0, max: 1000, default: 40, unit: "permille/(mm/s)", doc: "feed-forward of the target's velocity (after slew); about 1000 / the actuator's no-load speed in mm/s"}
  - {name: POS_SCALE, id: 26, boards: [deltahand], per_joint: true, min: 1000, max: 50000, default: 12000, unit: "um/1000 counts", write_modes: [IDLE], doc: "potentiometer scale; the reference's counts x 0.003 x 0.02 / 5 m is 12000"}
  - {name: POS_OFFSET_UM, id: 27, boards: [deltahand], per_joint: true, min: -20000, max: 20000, default: 0, unit: um, write_modes: [IDLE], doc: "position at 0 counts"}
  - {name: CAL_RAW_MIN, id: 30, boards: [telehand], per_joint: true, min: 0, max: 1023, default: 0, unit: counts, doc: "raw value at the slider's 0 mm end"}
  - {name: CAL_RAW_MAX, id: 31, boards: [telehand], per_joint: true, min: 0, max: 1023, default: 1023, unit: counts, doc: "raw value at the slider's 20 mm end"}
  - {name: CAL_INVERT, id: 32, boards: [telehand], per_joint: true, min: 0, max: 1, default: 0, doc: "1 if the slider reads backwards"}
  - {name: CAL_JOINT_MAP, id: 33, boards: [telehand], per_joint: true, min: 0, max: 11, default: [6, 8, 7, 3, 5, 4, 0, 2, 1, 9, 11, 10], doc: "joint driven by slider [index]; the default is the reference map"}
  - {name: FILTER_CUTOFF_HZ, id: 34, boards: [telehand], min: 0, max: 500, default: 40, unit: Hz, limited_by: [SCAN_HZ], doc: "slider first-order low-pass cutoff; 0 disables"}
  - {name: DEADBAND_COUNTS, id: 35, boards: [telehand], min: 0, max: 16, default: 1, unit: counts, doc: "slider jitter deadband (hysteresis on the filtered value)"}
  - {name: SCAN_HZ, id: 36, boards: [telehand], min: 100, max: 2500, default: 1000, unit: Hz, limited_by: [OVERSAMPLE, SLIDERS_HZ, SLIDERS_TWIN_HZ, TWIN_HZ, FILTER_CUTOFF_HZ], doc: "full 12-slider scans per second (timer-paced); each scan is filtered, and SLIDERS and twin frames go out on scan boundaries"}
  - {name: OVERSAMPLE, id: 37, boards: [telehand], min: 1, max: 4, default: 1, limited_by: [SCAN_HZ], doc: "conversions averaged per slider per scan; SCAN_HZ x 12 x OVERSAMPLE x 13 clocks must fit 80 % of ADC_CLOCK_KHZ"}
  - {name: ADC_CLOCK_KHZ, id: 39, boards: [telehand], min: 125, max: 1000, default: 1000, unit: kHz, limited_by: [SCAN_HZ], values: [125, 250, 500, 1000], doc: "ADC clock, one of 125, 250, 500, 1000 (prescaler 128 to 16); a conversion is 13 clocks. 1000 gives the lowest twin latency at about 9 effective bits (the low-pass averages the noise); 250 or less gives the datasheet's full 10-bit accuracy"}
  - {name: SLIDER_PIN, id: 38, boards: [telehand], per_joint: true, min: 0, max: 15, default: [0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13], doc: "analog pin (A0..A15) of slider [index]"}

# ---------------------------------------------------------------------------------------
# Behaviour: what the boards do with the bytes above. tools/protogen renders these tables
# into docs/protocol.md and sdk/tilde_sdk/protocol/behaviour.py, and hil/test_conformance.py
# runs every request row and every decoder row against both boards (virtual, or real ones
# given with --telehand-port / --deltahand-port). A behaviour the firmware has and these
# tables do not declare fails there. The wire-relevant part is in the schema hash.
behaviour:
  boards:
    deltahand:
      modes: [IDLE, POSITION, TWIN, ESTOP]
      boot_mode: IDLE
      requests: [HELLO, PING, SET_TARGETS, SET_MODE, CONFIG_GET, CONFIG_SET, CONFIG_STORE, STATS_GET, FAULT_CLEAR]
      host_link: "native USB CDC (Serial): the baud rate, parity and DTR the host sets are ignored; bytes flow as soon as the port is open"
      twin_link: "Serial1 (RX 0, TX 1) at twin_baud 8N1; takes SET_TARGETS only, every other frame is decoded, counted (rx_frames) and dropped"
    telehand:
      modes: [IDLE, TWIN]
      boot_mode: "IDLE, or TWIN when TWIN_ENABLE was stored as 1"
      requests: [HELLO, PING, SET_MODE, CONFIG_GET, CONFIG_SET, CONFIG_STORE, STATS_GET, FAULT_CLEAR]
      host_link: "UART0 through the Mega's USB bridge at HOST_BAUD (1000000 by default) 8N1; opening the port resets a real Mega (DTR auto-reset through its bootloader): wait for the first SLIDERS frame before sending"
      twin_link: "UART1 at twin_baud 8N1; sends SET_TARGETS at TWIN_HZ while TWIN_ENABLE is 1, reads nothing"

  link:
    - {topic: cobs, rule: "Consistent Overhead Byte Stuffing as Cheshire and Baker (1999) define it: each block is a code byte n (1-255) then n-1 data bytes; a block with n < 255 ends with an implied zero that is dropped after the last block; n = 255 is 254 data bytes with no implied zero. Frames are shorter than 254 bytes, so an encoder never emits 0xFF; a decoder accepts it. The frame ends with one 0x00."}
    - {topic: crc, rule: "CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) over the decoded header and payload; sent low byte first. check('123456789') = 0x29B1"}
    - {topic: seq, rule: "each sender numbers its frames per port, from 0 at boot, +1 a frame, wrapping at 65536. The boards do not check the host's seq: gaps, repeats and duplicates are all processed as they come"}
    - {topic: replies, rule: "a reply names its request: ACK and NACK carry request_id and request_seq, INFO, PONG, CONFIG_VALUE and STATS carry request_seq; requests are answered in the order they arrive, one reply each (SET_TARGETS gets none)"}
    - {topic: rejects, rule: "a frame the decoder rejects gets no reply of any kind; it only raises its STATS counter (see Decoder)"}
    - {topic: hello, rule: "HELLO is not needed before other requests, and streams run before any HELLO. INFO answers every HELLO, whatever version or hash it carries, so a host can name what the board runs; the host refuses a board whose protocol_version or schema_hash differs"}
    - {topic: joint_order, rule: "every 12-element array (SET_TARGETS, JOINT_STATE, SLIDERS.joint_um, per-joint parameters' index) is in joint order: joint 3f+k is tower k of finger f, fingers 0-3 at 135, 45, -45, -135 deg around the hand (sdk/tilde_sdk/hand/geometry.py); SLIDERS.raw, CAL_* and SLIDER_PIN are in slider order, CAL_JOINT_MAP maps slider to joint"}
    - {topic: streams, rule: "JOINT_STATE (DeltaHand, host port, every CONTROL_HZ/STATE_HZ control steps, every mode), SLIDERS (TeleHand, host port, at SLIDERS_HZ, SLIDERS_TWIN_HZ while twin forwarding is on), FAULT (DeltaHand, host port, once per fault raised), SET_TARGETS (TeleHand, twin port, at TWIN_HZ while TWIN_ENABLE is 1): all from boot, before any HELLO, with a full queue dropping whole frames (tx_dropped)"}
    - {topic: watchdog, rule: "DeltaHand, in POSITION and TWIN only: armed by entering the mode, fed by each accepted SET_TARGETS (from the host in POSITION, the twin port in TWIN). No accepted target for WATCHDOG_MS raises WATCHDOG (POSITION) or TWIN_LINK_LOST (TWIN) once, latched; the targets stop where the slewed target is. WATCHDOG_ACTION 0 (hold): the mode stays, the PID holds that target, and the next accepted target moves on at once; 1 (stop): the mode stays, the motors are off until the next accepted target. Either way the fault bit stays latched until FAULT_CLEAR; a FAULT_CLEAR while still no target comes raises it (and sends FAULT) again at the next control step. Not run in IDLE or ESTOP"}
    - {topic: faults, rule: "a fault is sent once as FAULT when raised and stays latched in fault_flags (JOINT_STATE, FAULT) and Status.FAULT_LATCHED until FAULT_CLEAR names its bit. STALL, ADC_RANGE and ADC_TIMEOUT switch their joint off until cleared; MOTOR_BOARD_LOST switches every motor off until the board is set up again (it is reported again if still down after FAULT_CLEAR); ESTOP holds the mode in ESTOP until cleared and SET_MODE IDLE; a latched fault refuses no request but SET_MODE IDLE out of ESTOP"}

  # The decoder's checks, in order; the first that fails rejects the frame and raises its
  # counter only. Each `frame` is built by the conformance test.
  decoder:
    - {check: empty, counter: null, frame: "00 00", doc: "a delimiter with no bytes before it: ignored, counted nowhere (a sender may prefix 0x00 to resynchronise)"}
    - {check: too_long, counter: err_too_long, frame: "a valid frame with max_payload + 1 bytes of payload", doc: "more than max_frame decoded bytes arrive before the delimiter (the decoded length counts, not the encoded): rejected whole at the delimiter, never truncated"}
    - {check: cobs, counter: err_cobs, frame: "05 01 02 00", doc: "a code byte promises more bytes than arrive before the delimiter"}
    - {check: short, counter: err_short, frame: "01 00", doc: "decoded to fewer than header + CRC (6) bytes; `01 00` decodes to 0 bytes and is short, not empty"}
    - {check: crc, counter: err_crc, frame: "a PING with its CRC's low byte inverted", doc: "the CRC does not match"}
    - {check: version, counter: err_version, frame: "a PING with version 2, CRC correct", doc: "another protocol_version"}
    - {check: unknown_id, counter: err_unknown_id, frame: "id 0x7F, no payload, CRC correct", doc: "an id this schema does not define"}
    - {check: length, counter: err_length, frame: "a PING with 11 payload bytes, CRC correct", doc: "the payload length is not the id's"}

  # Per request, board and mode: the one reply it gets. `send` gives the fields that
  # matter (names of params and enum values allowed; the rest 0); `detail` is a number, a
  # parameter's name, or =field (the value sent in that field); `then` is the mode after;
  # `after` lists requests sent first, once in the mode, each answered without NACK.
  # Ids of this schema that are not a board's requests get NACK UNKNOWN_MESSAGE, detail
  # the id, in every mode.
  requests:
    - {request: HELLO, boards: [deltahand, telehand], modes: any, send: {host_protocol_version: 1, host_schema_hash: HASH}, reply: INFO}
    - {request: HELLO, boards: [deltahand, telehand], modes: any, send: {host_protocol_version: 9, host_schema_hash: 0xDEADBEEF}, reply: INFO, doc: "another version or hash: INFO anyway"}
    - {request: PING, boards: [deltahand, telehand], modes: any, send: {token: 0x12345678}, reply: PONG, doc: "token and host_time_us echoed"}
    - {request: STATS_GET, boards: [deltahand, telehand], modes: any, send: {port: HOST}, reply: STATS}
    - {request: STATS_GET, boards: [deltahand, telehand], modes: any, send: {port: TWIN}, reply: STATS}
    - {request: STATS_GET, boards: [deltahand, telehand], modes: any, send: {port: 7}, reply: NACK, error: BAD_VALUE, detail: =port}
    - {request: FAULT_CLEAR, boards: [deltahand, telehand], modes: any, send: {mask: 0xFFFF}, reply: ACK, doc: "clears the named latched faults (and re-enables the joints they switched off); it never changes the mode"}

    - {request: SET_TARGETS, boards: [deltahand], modes: [POSITION], send: {target_um: 30000}, reply: none, doc: "taken: each target clamped to [TARGET_MIN_UM, TARGET_MAX_UM] of its joint, then slewed at SLEW_UM_PER_S; feeds the watchdog"}
    - {request: SET_TARGETS, boards: [deltahand], modes: [IDLE, TWIN, ESTOP], send: {target_um: 10000}, reply: none, doc: "ignored: no reply, no effect (TWIN takes targets from the twin port only)"}

    - {request: SET_MODE, boards: [deltahand], modes: [IDLE, POSITION, TWIN], send: {mode: IDLE}, reply: ACK, then: IDLE, doc: "motors off"}
    - {request: SET_MODE, boards: [deltahand], modes: [ESTOP], send: {mode: IDLE}, reply: NACK, error: FAULT_ACTIVE, detail: =mode, then: ESTOP, doc: "ESTOP is left only once its fault is cleared"}
    - {request: SET_MODE, boards: [deltahand], modes: [ESTOP], after: [{FAULT_CLEAR: {mask: 0x40}}], send: {mode: IDLE}, reply: ACK, then: IDLE}
    - {request: SET_MODE, boards: [deltahand], modes: [IDLE, POSITION, TWIN], send: {mode: POSITION}, reply: ACK, then: POSITION, doc: "from IDLE the targets start at the measured positions (within the limits); from TWIN they carry on from the commanded ones. NACK BUSY until the first control step after boot has measured the joints"}
    - {request: SET_MODE, boards: [deltahand], modes: [IDLE, POSITION, TWIN], send: {mode: TWIN}, reply: ACK, then: TWIN, doc: "whatever TWIN_ENABLE holds; with no twin frames, TWIN_LINK_LOST after WATCHDOG_MS"}
    - {request: SET_MODE, boards: [deltahand], modes: [ESTOP], send: {mode: POSITION}, reply: NACK, error: BAD_MODE, detail: =mode, then: ESTOP}
    - {request: SET_MODE, boards: [deltahand], modes: [ESTOP], send: {mode: TWIN}, reply: NACK, error: BAD_MODE, detail: =mode, then: ESTOP}
    - {request: SET_MODE, boards: [deltahand], modes: any, send: {mode: ESTOP}, reply: ACK, then: ESTOP, doc: "motors cut at once; latches ESTOP"}
    - {request: SET_MODE, boards: [deltahand], modes: any, send: {mode: 4}, reply: NACK, error: BAD_VALUE, detail: =mode}
    - {request: SET_MODE, boards: [telehand], modes: any, send: {mode: TWIN}, reply: ACK, then: TWIN, doc: "sets TWIN_ENABLE to 1 (not stored until SAVE)"}
    - {request: SET_MODE, boards: [telehand], modes: any, send: {mode: IDLE}, reply: ACK, then: IDLE, doc: "sets TWIN_ENABLE to 0"}
    - {request: SET_MODE, boards: [telehand], modes: any, send: {mode: ESTOP}, reply: ACK, then: IDLE, doc: "as IDLE: the TeleHand drives nothing"}
    - {request: SET_MODE, boards: [telehand], modes: any, send: {mode: POSITION}, reply: NACK, error: BAD_MODE, detail: =mode}
    - {request: SET_MODE, boards: [telehand], modes: any, send: {mode: 4}, reply: NACK, error: BAD_VALUE, detail: =mode}

    - {request: CONFIG_GET, boards: [deltahand], modes: any, send: {param: KP, index: 11}, reply: CONFIG_VALUE}
    - {request: CONFIG_GET, boards: [telehand], modes: any, send: {param: SCAN_HZ, index: 0}, reply: CONFIG_VALUE}
    - {request: CONFIG_GET, boards: [deltahand], modes: any, send: {param: SCAN_HZ, index: 0}, reply: NACK, error: UNKNOWN_PARAM, detail: =param, doc: "another board's parameter"}
    - {request: CONFIG_GET, boards: [telehand], modes: any, send: {param: KP, index: 0}, reply: NACK, error: UNKNOWN_PARAM, detail: =param, doc: "another board's parameter"}
    - {request: CONFIG_GET, boards: [deltahand, telehand], modes: any, send: {param: 999, index: 0}, reply: NACK, error: UNKNOWN_PARAM, detail: =param}
    - {request: CONFIG_GET, boards: [deltahand], modes: any, send: {param: KP, index: 12}, reply: NACK, error: BAD_INDEX, detail: =index}
    - {request: CONFIG_GET, boards: [telehand], modes: any, send: {param: SCAN_HZ, index: 1}, reply: NACK, error: BAD_INDEX, detail: =index, doc: "a parameter that is not per joint takes index 0 only"}

    # CONFIG_SET: checks in this order: write_modes (BAD_MODE, detail the param), the param
    # exists on this board (UNKNOWN_PARAM, the param), the index (BAD_INDEX, the index),
    # read-only (READ_ONLY, the param), the range (OUT_OF_RANGE, the param), `values`
    # (BAD_VALUE, the param), limited_by (OUT_OF_RANGE, the limiting param). CONFIG_VALUE
    # then carries the value now in force.
    - {request: CONFIG_SET, boards: [deltahand], modes: any, send: {param: KP, index: 3, value: 2500}, reply: CONFIG_VALUE}
    - {request: CONFIG_SET, boards: [deltahand], modes: [IDLE], send: {param: TARGET_MAX_UM, index: 0, value: 18000}, reply: CONFIG_VALUE}
    - {request: CONFIG_SET, boards: [deltahand], modes: [POSITION, TWIN, ESTOP], send: {param: TARGET_MAX_UM, index: 0, value: 18000}, reply: NACK, error: BAD_MODE, detail: =param, doc: "write_modes [IDLE]"}
    - {request: CONFIG_SET, boards: [deltahand], modes: [POSITION], send: {param: CONTROL_HZ, index: 5, value: 0}, reply: NACK, error: BAD_MODE, detail: =param, doc: "the mode is checked before the index and the range"}
    - {request: CONFIG_SET, boards: [deltahand], modes: any, send: {param: SCAN_HZ, index: 0, value: 1000}, reply: NACK, error: UNKNOWN_PARAM, detail: =param}
    - {request: CONFIG_SET, boards: [deltahand, telehand], modes: any, send: {param: 999, index: 0, value: 1}, reply: NACK, error: UNKNOWN_PARAM, detail: =param}
    - {request: CONFIG_SET, boards: [deltahand], modes: any, send: {param: KP, index: 12, value: 2500}, reply: NACK, error: BAD_INDEX, detail: =index}
    - {request: CONFIG_SET, boards: [deltahand], modes: any, send: {param: KP, index: 0, value: 100001}, reply: NACK, error: OUT_OF_RANGE, detail: =param}
    - {request: CONFIG_SET, boards: [deltahand], modes: any, send: {param: STATE_HZ, index: 0, value: 300}, reply: NACK, error: OUT_OF_RANGE, detail: CONTROL_HZ, doc: "limited_by: at most CONTROL_HZ (250 by default)"}
    - {request: CONFIG_SET, boards: [deltahand], modes: [IDLE], send: {param: TARGET_MIN_UM, index: 2, value: 19500}, reply: NACK, error: OUT_OF_RANGE, detail: TARGET_MAX_UM, doc: "limited_by: below TARGET_MAX_UM (19000 by default)"}
    - {request: CONFIG_SET, boards: [deltahand], modes: [IDLE, POSITION], send: {param: TWIN_ENABLE, index: 0, value: 1}, reply: CONFIG_VALUE, then: TWIN, doc: "takes effect at once (and at boot when stored)"}
    - {request: CONFIG_SET, boards: [deltahand], modes: [ESTOP], send: {param: TWIN_ENABLE, index: 0, value: 1}, reply: NACK, error: BAD_MODE, detail: =param, then: ESTOP, doc: "the value is written (CONFIG_DIRTY), but the mode cannot follow it"}
    - {request: CONFIG_SET, boards: [deltahand], modes: [TWIN], send: {param: TWIN_ENABLE, index: 0, value: 0}, reply: CONFIG_VALUE, then: POSITION, doc: "from TWIN to POSITION, carrying on from the commanded targets"}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: SLIDERS_HZ, index: 0, value: 500}, reply: CONFIG_VALUE}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: CAL_RAW_MAX, index: 12, value: 1000}, reply: NACK, error: BAD_INDEX, detail: =index}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: KP, index: 0, value: 2500}, reply: NACK, error: UNKNOWN_PARAM, detail: =param}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: SCAN_HZ, index: 0, value: 99}, reply: NACK, error: OUT_OF_RANGE, detail: =param}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: SLIDERS_HZ, index: 0, value: 2000}, reply: NACK, error: OUT_OF_RANGE, detail: SCAN_HZ, doc: "limited_by: at most SCAN_HZ (1000 by default)"}
    - {request: CONFIG_SET, boards: [telehand], modes: any, send: {param: ADC_CLOCK_KHZ, index: 0, value: 300}, reply: NACK, error: BAD_VALUE, detail: =param, doc: "values: 125, 250, 500 or 1000"}
    - {request: CONFIG_SET, boards: [telehand], modes: [IDLE], send: {param: TWIN_ENABLE, index: 0, value: 1}, reply: CONFIG_VALUE, then: TWIN}
    - {request: CONFIG_SET, boards: [telehand], modes: [TWIN], send: {param: TWIN_ENABLE, index: 0, value: 0}, reply: CONFIG_VALUE, then: IDLE}

    # CONFIG_STORE: the mode first (BAD_MODE, detail the action), then the action's value
    # (BAD_VALUE, the action), then the board's own checks.
    - {request: CONFIG_STORE, boards: [deltahand, telehand], modes: any, send: {action: SAVE}, reply: ACK, doc: "the configuration written and verified; CONFIG_DIRTY and CALIBRATION_DEFAULTS cleared"}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [IDLE], after: [{CONFIG_STORE: {action: SAVE}}], send: {action: LOAD}, reply: ACK}
    - {request: CONFIG_STORE, boards: [telehand], modes: any, after: [{CONFIG_STORE: {action: SAVE}}], send: {action: LOAD}, reply: ACK}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [IDLE], send: {action: DEFAULTS}, reply: ACK, doc: "the defaults in force, not stored until SAVE"}
    - {request: CONFIG_STORE, boards: [telehand], modes: [IDLE], send: {action: DEFAULTS}, reply: ACK}
    - {request: CONFIG_STORE, boards: [telehand], modes: [TWIN], send: {action: DEFAULTS}, reply: ACK, then: IDLE, doc: "TWIN_ENABLE's default is 0"}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [POSITION, TWIN, ESTOP], send: {action: LOAD}, reply: NACK, error: BAD_MODE, detail: =action, doc: "LOAD and DEFAULTS may change the limits: IDLE only"}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [POSITION, TWIN, ESTOP], send: {action: DEFAULTS}, reply: NACK, error: BAD_MODE, detail: =action}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [POSITION], send: {action: 9}, reply: NACK, error: BAD_MODE, detail: =action, doc: "the mode is checked before the value"}
    - {request: CONFIG_STORE, boards: [deltahand], modes: [IDLE], send: {action: 9}, reply: NACK, error: BAD_VALUE, detail: =action}
    - {request: CONFIG_STORE, boards: [telehand], modes: any, send: {action: 9}, reply: NACK, error: BAD_VALUE, detail: =action}
    - {request: CONFIG_STORE, boards: [telehand], modes: any, after: [{CONFIG_SET: {param: CAL_JOINT_MAP, index: 0, value: 8}}], send: {action: SAVE}, reply: NACK, error: BAD_VALUE, detail: CAL_JOINT_MAP, doc: "the joint map is not a permutation (two sliders drive joint 8): not saved"}
    - {request: CONFIG_STORE, boards: [deltahand, telehand], modes: [IDLE], fresh: true, send: {action: LOAD}, reply: NACK, error: STORAGE, detail: 0, doc: "no valid stored record: the configuration stays as it was (run on a fresh virtual board only)"}
