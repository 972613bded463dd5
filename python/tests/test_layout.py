"""The ctypes mirrors match the Rust structs: sizes and offsets from the generated table, from
the library's own layout tables, and as NumPy sees them."""

import ctypes
import unittest

import trolley
from trolley import _lib, _messages


class LayoutTest(unittest.TestCase):
    def test_mirrors_match_the_rust_layouts(self):
        self.assertEqual(_lib.layout_mismatches(), [])

    def test_pose_is_the_rust_size(self):
        self.assertEqual(ctypes.sizeof(trolley.Pose), 864)
        self.assertEqual(trolley.Pose.position_enu.offset, 88)
        self.assertEqual(_lib.lib.trolley_layout_size(b"trolley::Pose/v1"), 864)

    def test_a_wrong_mirror_would_be_caught(self):
        class Broken(ctypes.Structure):
            _fields_ = [("seq", ctypes.c_uint32)]

        saved = _messages.Header
        try:
            _messages.Header = Broken
            self.assertTrue(any("Header" in m for m in _lib.layout_mismatches()))
        finally:
            _messages.Header = saved

    def test_numpy_view_has_the_struct_offsets(self):
        try:
            import numpy as np
        except ImportError:
            self.skipTest("numpy not installed (pip install ./python[numpy])")
        dt = np.dtype(trolley.Pose)
        self.assertEqual(dt.itemsize, 864)
        for name, off in _messages.LAYOUTS["Pose"][1].items():
            self.assertEqual(dt.fields[name][1], off, name)
        poses = [trolley.Pose(), trolley.Pose()]
        poses[1].position_enu[0] = 3.5
        a = trolley.to_numpy(poses)
        self.assertEqual(a["position_enu"][1, 0], 3.5)

    def test_shortcuts_in_si_units(self):
        p = trolley.Pose()
        p.velocity_enu[0], p.velocity_enu[1] = 3.0, 4.0
        p.ypr[0] = 0.5
        p.header.host_real_ns = 1_500_000_000
        self.assertEqual((p.speed, p.yaw, p.t), (5.0, 0.5, 1.5))
        self.assertEqual(p.mode_name, "initializing")
        self.assertEqual(trolley.verdict(p), trolley.Verdict.STALE)


if __name__ == "__main__":
    unittest.main()
