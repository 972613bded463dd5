"""Loading libtrolley and declaring its functions; the message mirrors are checked here."""

import ctypes
import ctypes.util
import os

from . import _messages as m

_SEARCH = ["/usr/local/lib/libtrolley.so", "/usr/lib/libtrolley.so"]


def _load() -> ctypes.CDLL:
    path = os.environ.get("TROLLEY_LIBRARY")
    candidates = [path] if path else [ctypes.util.find_library("trolley"), *_SEARCH]
    errors = []
    for c in candidates:
        if not c:
            continue
        try:
            return ctypes.CDLL(c)
        except OSError as e:
            errors.append(str(e))
    raise ImportError(
        "libtrolley not found: install it with deploy/install.sh (or deploy/install.sh --sdk), "
        "or set TROLLEY_LIBRARY to its path" + (f" ({'; '.join(errors)})" if errors else "")
    )


lib = _load()

_c = ctypes
_P = _c.c_void_p
_DECLS = {
    "trolley_last_error": (_c.c_char_p, []),
    "trolley_status_name": (_c.c_char_p, [_c.c_int32]),
    "trolley_version": (_c.c_char_p, []),
    "trolley_client_open": (_c.c_int32, [_c.c_char_p, _c.POINTER(_P)]),
    "trolley_client_close": (None, [_P]),
    "trolley_client_cleanup_dead_nodes": (None, [_P]),
    "trolley_subscribe": (_c.c_int32, [_P, _c.c_char_p, _c.POINTER(_P)]),
    "trolley_subscriber_close": (None, [_P]),
    "trolley_subscriber_wait": (_c.c_int32, [_P, _P, _c.c_size_t, _c.c_int64]),
    "trolley_subscriber_try_next": (_c.c_int32, [_P, _P, _c.c_size_t]),
    "trolley_subscriber_latest": (_c.c_int32, [_P, _P, _c.c_size_t]),
    "trolley_subscriber_received": (_c.c_uint64, [_P]),
    "trolley_subscriber_lost": (_c.c_uint64, [_P]),
    "trolley_subscriber_type_name": (_c.c_char_p, [_P]),
    "trolley_subscriber_payload_size": (_c.c_size_t, [_P]),
    "trolley_now_monotonic_ns": (_c.c_uint64, []),
    "trolley_age_s": (_c.c_double, [_c.POINTER(m.Header)]),
    "trolley_pose_verdict": (_c.c_int32, [_c.POINTER(m.Pose), _c.c_double]),
    "trolley_pose_mode_name": (_c.c_char_p, [_c.c_uint8]),
    "trolley_layout_size": (_c.c_size_t, [_c.c_char_p]),
    "trolley_layout_offset": (_c.c_int64, [_c.c_char_p, _c.c_char_p]),
}
for _name, (_res, _args) in _DECLS.items():
    _f = getattr(lib, _name)
    _f.restype = _res
    _f.argtypes = _args

OK, TIMEOUT, NO_DATA = 0, 1, 2
E_ARGUMENT, E_PERMISSION, E_BUS, E_INTERNAL = -1, -2, -3, -4


def layout_mismatches() -> list:
    """Every difference between the ctypes mirrors, the generated layout table and the library."""
    out = []
    for name, (size, offsets) in m.LAYOUTS.items():
        cls = getattr(m, name)
        if ctypes.sizeof(cls) != size:
            out.append(f"{name}: ctypes size {ctypes.sizeof(cls)} != {size}")
        have = lib.trolley_layout_size(name.encode())
        if have != size:
            out.append(f"{name}: library size {have} != {size}")
        for field, off in offsets.items():
            mirror = getattr(cls, field, None)
            if mirror is None or mirror.offset != off:
                have = "missing" if mirror is None else mirror.offset
                out.append(f"{name}.{field}: ctypes offset {have} != {off}")
            lib_off = lib.trolley_layout_offset(name.encode(), field.encode())
            if lib_off != off:
                out.append(f"{name}.{field}: library offset {lib_off} != {off}")
        if [f[0] for f in cls._fields_] != list(offsets):
            out.append(f"{name}: fields differ from the layout table")
    return out


_bad = layout_mismatches()
if _bad:
    raise ImportError(
        "the trolley Python package and libtrolley disagree on message layouts (install matching "
        "versions): " + "; ".join(_bad)
    )
