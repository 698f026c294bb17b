/*
 * QEMU TCG plugin: exact counts of the guest instructions executed between two
 * marker addresses. Used by tools/m0_count.py on the Cortex-M0 bench image.
 *
 *   qemu-system-arm ... -plugin ./m0_insn_window.so,begin=0xADDR,end=0xADDR,out=FILE
 *
 * Every executed guest instruction adds 1 to a counter (an inline op placed in
 * front of each translated instruction, so it is exact whatever the block
 * boundaries, chaining or early exits). On each execution of the instruction at
 * `begin` the counter is snapshotted; on the next execution of the instruction
 * at `end`, one line "WINDOW <n>" is written: n counts the instruction at
 * `begin` and everything after it, up to but not including the one at `end`.
 * Several begin/end pairs give several lines, in execution order. Addresses are
 * Thumb function addresses with or without the low bit.
 *
 * Debian's QEMU 7.2 is built with plugin support but ships no qemu-plugin.h,
 * so the few declarations this needs are written out below; they match QEMU
 * 7.2's include/qemu/qemu-plugin.h (QEMU_PLUGIN_VERSION 1). Build:
 *   cc -O2 -shared -fPIC -o m0_insn_window.so tools/m0_insn_window.c
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- subset of QEMU 7.2 include/qemu/qemu-plugin.h ---------------------- */
#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))
#define QEMU_PLUGIN_VERSION 1

typedef uint64_t qemu_plugin_id_t;

typedef struct qemu_info_t {
  const char* target_name;
  struct {
    int min;
    int cur;
  } version;
  bool system_emulation;
  union {
    struct {
      int smp_vcpus;
      int max_vcpus;
    } system;
  };
} qemu_info_t;

struct qemu_plugin_tb;
struct qemu_plugin_insn;

enum qemu_plugin_cb_flags {
  QEMU_PLUGIN_CB_NO_REGS,
  QEMU_PLUGIN_CB_R_REGS,
  QEMU_PLUGIN_CB_RW_REGS,
};

enum qemu_plugin_op {
  QEMU_PLUGIN_INLINE_ADD_U64,
};

typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void* userdata);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void* userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb* tb);

void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn* insn,
                                            qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void* userdata);
void qemu_plugin_register_vcpu_insn_exec_inline(struct qemu_plugin_insn* insn,
                                                enum qemu_plugin_op op, void* ptr,
                                                uint64_t imm);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb* tb);
struct qemu_plugin_insn* qemu_plugin_tb_get_insn(const struct qemu_plugin_tb* tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn* insn);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb,
                                    void* userdata);
void qemu_plugin_outs(const char* string);

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;
QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t* info,
                                           int argc, char** argv);
/* ------------------------------------------------------------------------- */

static uint64_t g_begin = UINT64_MAX;
static uint64_t g_end = UINT64_MAX;
static uint64_t g_insns; /* all guest instructions executed so far (one vCPU) */
static uint64_t g_start;
static bool g_open;
static unsigned long g_windows;
static FILE* g_out;

static void emit(const char* line) {
  if (g_out != NULL) {
    fputs(line, g_out);
    fflush(g_out);
  } else {
    qemu_plugin_outs(line);
  }
}

static void on_begin(unsigned int vcpu, void* udata) {
  (void)vcpu;
  (void)udata;
  g_start = g_insns;
  g_open = true;
}

static void on_end(unsigned int vcpu, void* udata) {
  (void)vcpu;
  (void)udata;
  if (!g_open) {
    emit("ERROR end marker reached without begin\n");
    return;
  }
  char line[64];
  snprintf(line, sizeof line, "WINDOW %" PRIu64 "\n", g_insns - g_start);
  emit(line);
  g_open = false;
  ++g_windows;
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb* tb) {
  (void)id;
  const size_t n = qemu_plugin_tb_n_insns(tb);
  for (size_t i = 0; i < n; ++i) {
    struct qemu_plugin_insn* insn = qemu_plugin_tb_get_insn(tb, i);
    const uint64_t pc = qemu_plugin_insn_vaddr(insn);
    /* Whether QEMU runs a snapshot callback before or after this
     * instruction's counting op, it does so the same way at both markers, so
     * the difference is the count of [begin, end) either way. */
    if (pc == g_begin) {
      qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
    } else if (pc == g_end) {
      qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
    }
    qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &g_insns, 1);
  }
}

static void on_exit_cb(qemu_plugin_id_t id, void* udata) {
  (void)id;
  (void)udata;
  char line[96];
  snprintf(line, sizeof line, "TOTAL %" PRIu64 " windows %lu%s\n", g_insns, g_windows,
           g_open ? " (last window still open)" : "");
  emit(line);
  if (g_out != NULL) {
    fclose(g_out);
    g_out = NULL;
  }
}

static bool parse_addr(const char* s, uint64_t* out) {
  char* endp = NULL;
  const unsigned long long v = strtoull(s, &endp, 0);
  if (endp == s || *endp != '\0') {
    return false;
  }
  *out = (uint64_t)v & ~(uint64_t)1; /* Thumb bit */
  return true;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t* info,
                                           int argc, char** argv) {
  if (info->system_emulation && info->system.max_vcpus > 1) {
    fprintf(stderr, "m0_insn_window: one vCPU only\n");
    return -1;
  }
  const char* out_path = NULL;
  for (int i = 0; i < argc; ++i) {
    const char* a = argv[i];
    bool ok = false;
    if (strncmp(a, "begin=", 6) == 0) {
      ok = parse_addr(a + 6, &g_begin);
    } else if (strncmp(a, "end=", 4) == 0) {
      ok = parse_addr(a + 4, &g_end);
    } else if (strncmp(a, "out=", 4) == 0) {
      out_path = a + 4;
      ok = true;
    }
    if (!ok) {
      fprintf(stderr, "m0_insn_window: bad argument '%s'\n", a);
      return -1;
    }
  }
  if (g_begin == UINT64_MAX || g_end == UINT64_MAX || g_begin == g_end) {
    fprintf(stderr, "m0_insn_window: need begin=ADDR,end=ADDR (distinct)\n");
    return -1;
  }
  if (out_path != NULL) {
    g_out = fopen(out_path, "w");
    if (g_out == NULL) {
      fprintf(stderr, "m0_insn_window: cannot open %s\n", out_path);
      return -1;
    }
  }
  qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
  qemu_plugin_register_atexit_cb(id, on_exit_cb, NULL);
  return 0;
}
