#!/usr/bin/env python3
"""Generates src/tables.rs: the message and signal tables of the PacMOD DBCs 2.0.1, 3.4.1,
12.3.0 and 14.1.0, from inputs inside the repository:

* PacMOD 2 (DBC 2.0.1): AutonomouStuff's MIT DBC file, testdata/pacmod/dbc/as_pacmod_v2_2.0.1.dbc;
* PacMOD 3 (3.4.1, 12.3.0, 14.1.0): tools/pacmod3_layouts.tsv, our transcription of the layouts
  (no DBC file of those versions is vendored; its header says where they come from).

Usage (from shared/pacmod):
    python3 tools/gen_tables.py ../../testdata/pacmod/dbc/as_pacmod_v2_2.0.1.dbc \
        tools/pacmod3_layouts.tsv | rustfmt --edition 2024 > src/tables.rs

CI regenerates it and fails when the committed file differs (.ci/generated-check). A unit test
re-checks the tables against the golden vectors in testdata/pacmod.
"""
import re
import sys

SECTIONS = [
    ("PACMOD2_2_0_1", "2.0.1"),
    ("PACMOD3_3_4_1", "3.4.1"),
    ("PACMOD3_12_3_0", "12.3.0"),
    ("PACMOD3_14_1_0", "14.1.0"),
]
SENTINEL_LABELS = {"RESERVED", "ERROR", "NOT_AVAIL"}

# Per-message minimum lengths from the driver rules (core fields); other messages need every
# signal (the highest byte any signal touches).
MIN_LEN = {
    "3": {0x22C: 7, 0x400: 2, 0x228: 4, 0x200: 7, 0x204: 7, 0x010: 2, 0x407: 8, 0x40D: 2},
    "2": {0x06E: 6, 0x06F: 2, 0x064: 3, 0x066: 3, 0x068: 6, 0x06C: 6, 0x06A: 1, 0x07A: 8,
          0x070: 8, 0x071: 8, 0x072: 8, 0x073: 8, 0x074: 8, 0x075: 8, 0x081: 2},
}


def key_of(name, gen):
    k = name.lower()
    # The same name for the same meaning in both generations (docs/interfaces.md#43-decoder-output).
    if gen == "2" and k == "steering_rpt_1":
        k = "steering_rpt"
    return k


def be_offset(sb):
    """DBC Motorola start bit (the MSB) → offset of the MSB in the frame read as a big-endian
    bit string (bit 0 = the MSB of byte 0)."""
    return (sb // 8) * 8 + (7 - sb % 8)


def inv_scale(scale):
    if scale >= 1 or scale <= 0:
        return 0.0
    inv = 1.0 / scale
    return float(round(inv)) if abs(inv - round(inv)) < 1e-6 else 0.0


def fnum(x):
    s = repr(float(x))
    return s if ("e" in s or "." in s) else s + ".0"


def as_raw(v, length, signed):
    """A value-table entry as the decoder's raw value: the DBC writes the tables of signed
    signals with unsigned bit patterns (GEAR_NUMBER, int6: 59..63), the decoder sign-extends."""
    return v - (1 << length) if signed and v >= (1 << (length - 1)) else v


def signal(name, sb, length, signed, scale, offset, unit, labels):
    return {
        "name": name, "start": be_offset(sb), "len": length, "signed": signed,
        "scale": float(scale), "offset": float(offset), "unit": unit,
        "sentinels": [as_raw(raw, length, signed) for raw, label in labels
                      if label.strip() in SENTINEL_LABELS],
    }


def read_dbc(path):
    """The messages of a DBC file (BO_/SG_/VAL_ and GenMsgCycleTime), signals by position."""
    messages, by_id, cycles, values = [], {}, {}, {}
    cur = None
    for line in open(path, encoding="latin-1"):
        m = re.match(r"^BO_ (\d+) (\w+)\s*:\s*(\d+)", line)
        if m:
            cur = {"id": int(m.group(1)) & 0x7FF, "name": m.group(2), "dlc": int(m.group(3)),
                   "raw": []}
            messages.append(cur)
            by_id[cur["id"]] = cur
            continue
        m = re.match(r'^\s+SG_ (\w+)\s*:\s*(\d+)\|(\d+)@([01])([+-])\s*\(([^,]+),([^)]+)\)'
                     r'\s*\[[^\]]*\]\s*"([^"]*)"', line)
        if m and cur is not None:
            name, sb, ln, order, sign, scale, offset, unit = m.groups()
            assert order == "0", f"{name}: only Motorola (big-endian) signals are expected"
            cur["raw"].append((name, int(sb), int(ln), sign == "-", scale, offset, unit))
            continue
        if not line.strip():
            cur = None
        m = re.match(r'^BA_ "GenMsgCycleTime" BO_ (\d+) (\d+)\s*;', line)
        if m:
            cycles[int(m.group(1)) & 0x7FF] = int(m.group(2))
        m = re.match(r"^VAL_ (\d+) (\w+) (.*);", line)
        if m:
            pairs = re.findall(r'(\d+) "([^"]*)"', m.group(3))
            values[(int(m.group(1)) & 0x7FF, m.group(2))] = [(int(r), lab) for r, lab in pairs]
    for msg in messages:
        msg["cycle"] = cycles.get(msg["id"], 0)
        sigs = [signal(n, sb, ln, sg, sc, of, u, values.get((msg["id"], n), []))
                for n, sb, ln, sg, sc, of, u in msg.pop("raw")]
        msg["signals"] = sorted(sigs, key=lambda s: s["start"])
    return messages, []


def read_tsv(path, version):
    """The messages of one DBC version in our layout file, in the file's order."""
    messages, others, by_id = [], [], {}
    for line in open(path, encoding="utf-8"):
        if line.startswith("#") or not line.strip():
            continue
        f = line.rstrip("\n").split("\t")
        if f[1] != version:
            continue
        if f[0] == "M":
            msg = {"id": int(f[2], 16), "name": f[3], "dlc": int(f[4]), "cycle": int(f[5]),
                   "signals": []}
            messages.append(msg)
            by_id[msg["id"]] = msg
        elif f[0] == "S":
            _, _, hid, name, sb, ln, signed, scale, offset, unit, vals = f
            labels = []
            for v in filter(None, (x.strip() for x in vals.split(";"))):
                raw, _, label = v.partition("=")
                labels.append((int(raw), label))
            by_id[int(hid, 16)]["signals"].append(
                signal(name, int(sb), int(ln), signed == "1", scale, offset, unit, labels))
        elif f[0] == "O":
            others.append((int(f[2], 16), f[3]))
        else:
            raise SystemExit(f"{path}: unknown row kind {f[0]!r}")
    return messages, others


def main(dbc2, tsv3):
    out = []
    w = out.append
    w("// @generated by tools/gen_tables.py from testdata/pacmod/dbc/as_pacmod_v2_2.0.1.dbc and")
    w("// tools/pacmod3_layouts.tsv — do not edit by hand.")
    w("//! Message and signal tables of the PacMOD DBCs (2.0.1, 3.4.1, 12.3.0, 14.1.0).")
    w("")
    w("use crate::defs::{MessageDef, MessageKind, SignalDef};")
    w("")
    for const, version in SECTIONS:
        gen = "2" if version.startswith("2.") else "3"
        messages, others = read_dbc(dbc2) if gen == "2" else read_tsv(tsv3, version)
        w(f"/// Every message of DBC {version} that has a layout.")
        w(f"pub static {const}: &[MessageDef] = &[")
        for msg in sorted(messages, key=lambda m: m["id"]):
            kind = "Command" if msg["name"].endswith("_CMD") or msg["name"] == "SUPERVISORY_CTRL" else "Report"
            top = max((((s["start"] + s["len"] - 1) // 8) + 1 for s in msg["signals"]), default=0)
            min_len = MIN_LEN[gen].get(msg["id"], top)
            w("    MessageDef {")
            w(f"        id: 0x{msg['id']:03X},")
            w(f"        name: \"{msg['name']}\",")
            w(f"        key: \"{key_of(msg['name'], gen)}\",")
            w(f"        dlc: {msg['dlc']},")
            w(f"        cycle_ms: {msg['cycle']},")
            w(f"        kind: MessageKind::{kind},")
            w(f"        min_len: {min_len},")
            w("        signals: &[")
            for s in msg["signals"]:
                sent = ", ".join(str(x) for x in s["sentinels"])
                w(f"            SignalDef {{ name: \"{s['name']}\", key: \"{s['name'].lower()}\", start: {s['start']}, len: {s['len']}, "
                  f"signed: {'true' if s['signed'] else 'false'}, scale: {fnum(s['scale'])}, inv_scale: {fnum(inv_scale(s['scale']))}, "
                  f"offset: {fnum(s['offset'])}, unit: \"{s['unit']}\", sentinels: &[{sent}] }},")
            w("        ],")
            w("    },")
        w("];")
        w("")
        w(f"/// Messages of DBC {version} without a layout here (recognised, not decoded).")
        w(f"pub static {const}_OTHER: &[(u16, &str)] = &[")
        for i, n in sorted(others):
            w(f"    (0x{i:03X}, \"{n}\"),")
        w("];")
        w("")
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
