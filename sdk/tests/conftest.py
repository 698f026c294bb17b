"""Shared fixtures: the firmware's protocol code, loaded through ctypes.

The cross-language tests need libtilde_proto_host.so from the native build. It is
found through $TILDE_PROTO_HOST, else build/native/firmware/test/native/ under the
repository root. A missing or mismatched library fails those tests (never skips
them): build it with `make native`.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import pytest
from native_codec import NativeCodec

from tilde_sdk.protocol import SCHEMA_HASH

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_LIB = REPO_ROOT / "build" / "native" / "firmware" / "test" / "native" / "libtilde_proto_host.so"
_SOURCES = [
    *sorted((REPO_ROOT / "firmware" / "common" / "protocol").glob("*.[ch]pp")),
    REPO_ROOT / "firmware" / "test" / "native" / "proto_host.cpp",
]


def proto_host_path() -> Path:
    env = os.environ.get("TILDE_PROTO_HOST")
    return Path(env) if env else DEFAULT_LIB


@pytest.fixture(scope="session")
def native() -> NativeCodec:
    """The C++ encoder and decoder (libtilde_proto_host.so)."""
    path = proto_host_path()
    how = "$TILDE_PROTO_HOST" if os.environ.get("TILDE_PROTO_HOST") else "the default path"
    if not path.is_file():
        pytest.fail(
            f"libtilde_proto_host.so not found at {path} ({how}). Build it with `make native` "
            "(or set TILDE_PROTO_HOST to the library); the cross-language tests need it.",
            pytrace=False,
        )
    try:
        codec = NativeCodec(path)
    except OSError as exc:
        pytest.fail(f"cannot load {path}: {exc}. Rebuild it with `make native`.", pytrace=False)
    if codec.schema_hash != SCHEMA_HASH:
        pytest.fail(
            f"{path} was built from another schema (0x{codec.schema_hash:08X}, the SDK has "
            f"0x{SCHEMA_HASH:08X}). Rebuild it with `make native`.",
            pytrace=False,
        )
    mtime = path.stat().st_mtime
    stale = [p.name for p in _SOURCES if p.is_file() and p.stat().st_mtime > mtime]
    if stale:
        warnings.warn(
            f"{path} is older than {', '.join(stale)}; run `make native` to test the current sources",
            stacklevel=1,
        )
    return codec


@pytest.fixture(autouse=True)
def _config_copies(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Configuration copies (written on every CONFIG_STORE SAVE) go to a temporary folder, not ~/.config."""
    monkeypatch.setenv("TILDE_CONFIG_DIR", str(tmp_path_factory.mktemp("config-copies")))
