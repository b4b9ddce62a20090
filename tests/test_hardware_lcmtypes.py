"""LCM types: the committed Python is what lcm-gen makes of lcmtypes/*.lcm."""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from exo_drake.hardware import regen_lcmtypes
from exo_drake.hardware.lcmtypes import (exo_command, exo_diagnostics,
                                         exo_status, x2_robot_status)


def test_regenerating_reproduces_committed_files(tmp_path):
    if regen_lcmtypes.find_lcm_gen() is None:
        pytest.skip("lcm-gen not found (install the `lcm` pip package)")
    if not all((regen_lcmtypes.LCM_SOURCE_DIR / f).is_file()
               for f in regen_lcmtypes.LCM_FILES):
        pytest.skip("lcmtypes/*.lcm sources not present (not a source tree)")
    written = regen_lcmtypes.regen(tmp_path)
    names = sorted(str(p.relative_to(tmp_path)) for p in written)
    # lcm-gen writes one Python module per struct plus the package
    # __init__.py, one C++ header and one Java source per struct.
    types = ["exo_command", "exo_diagnostics", "exo_ready", "exo_status",
             "x2_robot_status"]
    assert names == sorted(
        ["exo_lcm/__init__.py"] + [f"exo_lcm/{t}.py" for t in types]
        + [f"cpp/exo_lcm/{t}.hpp" for t in types]
        + [f"java/exo_lcm/{t}.java" for t in types])
    for p in written:
        committed = regen_lcmtypes.COMMITTED_DIR / p.relative_to(tmp_path)
        assert p.read_bytes() == committed.read_bytes(), (
            f"{p.name} differs from the committed file: run "
            "`python -m exo_drake.hardware.regen_lcmtypes` (lcm-gen version?)")


def _status() -> exo_status:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = 1_234_567, 42, 4
    m.joint_position = [0.1, -0.2, 0.3, -0.4]
    m.joint_velocity = [1.0, 2.0, 3.0, 4.0]
    m.joint_torque = [5.0, 6.0, 7.0, 8.0]
    m.backpack_pitch, m.backpack_rate = 0.05, -0.01
    m.grf_left, m.grf_right = [10.0, 300.0], [-5.0, 200.0]
    m.has_horizontal_grf, m.enable = False, True
    m.session, m.tag = 2 ** 62 + 3, bytes(range(32))
    return m


def test_status_round_trip_and_size():
    m = _status()
    data = m.encode()
    # 8 fingerprint + 8 utime + 4 sequence + 1 num_joints + 3*4*8 joint
    # arrays + 2*8 IMU + 2*2*8 GRF + 2 booleans + has_load_cells + 2*2*8
    # load cells + 8 session + 32 tag = 241 bytes, the tag last
    # (hardware/auth.py signs all bytes before it).
    assert len(data) == 8 + 8 + 4 + 1 + 96 + 16 + 32 + 2 + 1 + 32 + 8 + 32
    assert data[-32:] == bytes(range(32))
    d = exo_status.decode(data)
    assert d.session == 2 ** 62 + 3 and d.tag == bytes(range(32))
    assert (d.utime, d.sequence, d.num_joints) == (1_234_567, 42, 4)
    assert list(d.joint_position) == [0.1, -0.2, 0.3, -0.4]
    assert list(d.joint_torque) == [5.0, 6.0, 7.0, 8.0]
    assert list(d.grf_right) == [-5.0, 200.0]
    assert d.has_horizontal_grf is False and d.enable is True


def test_command_round_trip_and_type_mismatch():
    c = exo_command()
    c.utime, c.status_sequence, c.num_joints = 9, 41, 4
    c.motor_torque = [80.0, -80.0, 0.5, 0.0]
    c.enable, c.controller_mode, c.fault_bits = True, 1, 64
    c.session, c.sequence, c.robot_session = 7, 2 ** 40, 2 ** 62 + 3
    c.tag = b"\xff" * 32
    data = c.encode()
    # 8 + 8 utime + 4 + 1 + 4*8 torques + 2 int8 + 4 fault_bits + 3*8
    # session fields + 32 tag = 115 bytes, the tag last
    assert len(data) == 115 and data[-32:] == b"\xff" * 32
    d = exo_command.decode(data)
    assert list(d.motor_torque) == [80.0, -80.0, 0.5, 0.0]
    assert (d.status_sequence, d.controller_mode, d.fault_bits) == (41, 1, 64)
    assert (d.session, d.sequence, d.robot_session) == (7, 2 ** 40,
                                                        2 ** 62 + 3)
    # The fingerprints differ, so a command on the status channel is
    # refused by decode (serializer.decode_message turns this into an
    # UndecodableMessage, which the loops ignore).
    with pytest.raises(ValueError):
        exo_status.decode(c.encode())
    with pytest.raises((ValueError, struct.error)):
        exo_status.decode(_status().encode()[:50])  # truncated


def _lcm_include() -> Path | None:
    try:
        import lcm  # noqa: PLC0415 -- optional here, as in regen_lcmtypes
    except ImportError:
        return None
    inc = Path(lcm.__file__).resolve().parent.parent / "include"
    return inc if (inc / "lcm" / "lcm_coretypes.h").is_file() else None


def test_cpp_headers_compile_and_encode_like_python(tmp_path):
    """The shipped C++ headers compile with g++ and a C++ program encodes
    an exo_status to the same bytes as the Python type (fingerprint and
    layout agree)."""
    gxx, inc = shutil.which("g++"), _lcm_include()
    if gxx is None or inc is None:
        pytest.skip("g++ or the lcm wheel's include/ not found")
    cpp = regen_lcmtypes.COMMITTED_DIR / "cpp"
    src = tmp_path / "enc.cpp"
    src.write_text('''
#include <cstdio>
#include <vector>
#include "exo_lcm/exo_status.hpp"
#include "exo_lcm/exo_command.hpp"
#include "exo_lcm/x2_robot_status.hpp"
#include "exo_lcm/exo_diagnostics.hpp"
int main() {
  exo_lcm::exo_status m;
  m.utime = 1234567; m.sequence = 42; m.num_joints = 4;
  m.joint_position = {0.1, -0.2, 0.3, -0.4};
  m.joint_velocity = {1.0, 2.0, 3.0, 4.0};
  m.joint_torque = {5.0, 6.0, 7.0, 8.0};
  m.backpack_pitch = 0.05; m.backpack_rate = -0.01;
  m.grf_left[0] = 10.0; m.grf_left[1] = 300.0;
  m.grf_right[0] = -5.0; m.grf_right[1] = 200.0;
  m.has_horizontal_grf = 0; m.enable = 1;
  m.session = (1LL << 62) + 3;
  for (int i = 0; i < 32; i++) m.tag[i] = i;
  std::vector<unsigned char> buf(m.getEncodedSize());
  m.encode(buf.data(), 0, buf.size());
  for (auto b : buf) std::printf("%02x", b);
  exo_lcm::x2_robot_status r; exo_lcm::exo_diagnostics d;
  return r.getEncodedSize() > 0 && d.getEncodedSize() > 0 ? 0 : 1;
}
''')
    exe = tmp_path / "enc"
    subprocess.run([gxx, "-std=c++11", "-Wall", "-Werror", "-I", str(cpp),
                    "-I", str(inc), str(src), "-o", str(exe)], check=True,
                   capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True,
                         text=True).stdout
    assert bytes.fromhex(out) == _status().encode()


# lcm-spy's way of reading a message (lcm.jar, lcm/spy/Spy.java,
# MySubscriber.messageReceived): the first 8 bytes are the fingerprint,
# LCMTypeDatabase (lcm.util.ClassDiscoverer over the class path) gives the
# class with that LCM_FINGERPRINT, and its DataInput constructor decodes the
# whole message; the viewer then shows its public fields by reflection.
# This program does exactly that and prints each field (doubles as their
# IEEE bits, so the comparison is exact).
SPY_READ = r'''
import java.io.*;
import java.lang.reflect.*;
import java.nio.file.*;
import lcm.spy.LCMTypeDatabase;

public class SpyRead {
  static String text(Object v) {
    if (v instanceof Double)
      return "d" + Long.toHexString(Double.doubleToRawLongBits((Double) v));
    if (v != null && v.getClass().isArray()) {
      StringBuilder b = new StringBuilder("[");
      for (int i = 0; i < Array.getLength(v); i++)
        b.append(i > 0 ? "," : "").append(text(Array.get(v, i)));
      return b.append("]").toString();
    }
    return String.valueOf(v);
  }
  public static void main(String[] args) throws Exception {
    LCMTypeDatabase db = new LCMTypeDatabase();
    for (String path : args) {
      byte[] data = Files.readAllBytes(Paths.get(path));
      long fp = new DataInputStream(new ByteArrayInputStream(data)).readLong();
      Class<?> cls = db.getClassByFingerprint(fp);
      System.out.println("@" + (cls == null ? "none" : cls.getName()));
      if (cls == null) continue;
      Object o = cls.getConstructor(DataInput.class).newInstance(
          new DataInputStream(new ByteArrayInputStream(data)));
      for (Field f : cls.getFields())
        if (!Modifier.isStatic(f.getModifiers()))
          System.out.println(f.getName() + "\t" + text(f.get(o)));
    }
  }
}
'''


def _value(typ: str, name: str, i: int, rng):
    if typ == "double":       # magnitudes 1e-3 .. 1e3, any sign
        return float(rng.normal() * 10.0 ** int(rng.integers(-3, 4)))
    if typ == "boolean":
        return i % 2 == 0
    if typ == "string":
        return "NODE_LOST: node 3 (right hip drive)"
    if typ == "byte":         # the tag: 0..255 (Java reads it signed)
        return int(rng.integers(0, 256))
    if name.startswith("num_"):
        return 4 if "joint" in name else 5
    return int(rng.integers(-100, 100))


def _filled(cls, seed: int):
    """A message of ``cls`` with every field set (arrays sized by their
    dimension, a number or a field set before them)."""
    m = cls()
    rng = np.random.default_rng(seed)
    for name, typ, dims in zip(cls.__slots__, cls.__typenames__,
                               cls.__dimensions__):
        if dims:            # a fixed size or the name of a size field
            n = dims[0] if isinstance(dims[0], int) else getattr(m, dims[0])
            setattr(m, name, [_value(typ, name, i, rng) for i in range(n)])
        else:
            setattr(m, name, _value(typ, name, 0, rng))
    return m


def _java_value(typ: str, text: str):
    if typ == "double":
        return struct.unpack(">d", bytes.fromhex(text[1:].rjust(16, "0")))[0]
    if typ == "boolean":
        return {"true": True, "false": False}[text]
    if typ == "string":
        return text
    if typ == "byte":         # Java's byte is signed
        return int(text) & 0xFF
    return int(text)


def test_lcm_spy_reads_every_type_from_the_jar(tmp_path):
    """The jar that `regen_lcmtypes --jar` builds is what lcm-spy reads:
    lcm-spy's own type lookup (LCMTypeDatabase) finds each of the four
    types by the fingerprint of the bytes Python publishes and decodes
    every field to the value Python encoded."""
    javac, java = shutil.which("javac"), shutil.which("java")
    lcm_jar = regen_lcmtypes.lcm_jar()
    if not (javac and java and shutil.which("jar") and lcm_jar):
        pytest.skip("a JDK (javac, jar, java) and lcm.jar are needed")
    jar = regen_lcmtypes.build_jar(tmp_path / "exo_lcm.jar", tmp_path / "w")
    (tmp_path / "SpyRead.java").write_text(SPY_READ)
    subprocess.run([javac, "-cp", str(lcm_jar), "-d", str(tmp_path),
                    str(tmp_path / "SpyRead.java")], check=True,
                   capture_output=True, text=True)
    types = (exo_status, exo_command, exo_diagnostics, x2_robot_status)
    msgs = [_filled(cls, seed) for seed, cls in enumerate(types)]
    files = []
    for m in msgs:
        files.append(tmp_path / f"{type(m).__name__}.bin")
        files[-1].write_bytes(m.encode())
    cp = ":".join(map(str, (lcm_jar, jar, tmp_path)))
    out = subprocess.run([java, "-Djava.awt.headless=true", "-cp", cp,
                          "SpyRead", *map(str, files)], check=True,
                         capture_output=True, text=True,
                         env={"PATH": "/usr/bin:/bin"}).stdout
    blocks = out.split("@")[1:]
    assert len(blocks) == 4
    for m, block in zip(msgs, blocks):
        lines = block.strip().split("\n")
        assert lines[0] == f"exo_lcm.{type(m).__name__}"
        fields = dict(ln.split("\t", 1) for ln in lines[1:])
        cls = type(m)
        assert set(fields) == set(cls.__slots__)
        for name, typ, dims in zip(cls.__slots__, cls.__typenames__,
                                   cls.__dimensions__):
            got = fields[name]
            if dims:
                got = [_java_value(typ, t) for t in got[1:-1].split(",")]
            else:
                got = _java_value(typ, got)
            want = getattr(m, name)
            want = list(want) if dims else want   # (the tag decodes as bytes)
            assert want == got, (cls.__name__, name)
