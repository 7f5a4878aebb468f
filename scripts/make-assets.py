#!/usr/bin/env python3
"""Writes the bundled scene assets in scenes/assets/ (run from the repository root).

- trough.stl: a trough 300 mm wide (x), 120 mm high (y), 200 mm long (z) with 20 mm walls,
  floor and ends, open at the top; binary STL in millimetres, outward normals
  (sph-trough-3d).
- chirp.wav: a 2 -> 6 kHz linear chirp of 4 ms with 0.5 ms raised-cosine edges, 48 kHz,
  16-bit mono, peak 0.9 (the cone velocity of sph-speaker-room-2d).
"""
import math
import struct
import wave

def trough(path):
    """A box 300 x 120 x 200 mm (x, y up, z) with a pocket 260 x 100 x 160 mm open at the
    top: 20 mm walls and floor, closed ends. Each face is listed with its outward normal
    and its triangles are turned to match it."""
    X, Y, Z, T = 300.0, 120.0, 200.0, 20.0
    A, B, C, D = (0, Y, 0), (X, Y, 0), (X, Y, Z), (0, Y, Z)
    a, b, c, d = (T, Y, T), (X - T, Y, T), (X - T, Y, Z - T), (T, Y, Z - T)
    fa, fb, fc, fd = (T, T, T), (X - T, T, T), (X - T, T, Z - T), (T, T, Z - T)
    quads = [
        ((0, 0, 0), (X, 0, 0), (X, 0, Z), (0, 0, Z), (0, -1, 0)),  # outer bottom
        ((0, 0, 0), (0, 0, Z), D, A, (-1, 0, 0)),  # outer x = 0
        ((X, 0, 0), B, C, (X, 0, Z), (1, 0, 0)),  # outer x = X
        ((0, 0, 0), A, B, (X, 0, 0), (0, 0, -1)),  # outer z = 0
        ((0, 0, Z), (X, 0, Z), C, D, (0, 0, 1)),  # outer z = Z
        (A, B, b, a, (0, 1, 0)),  # rim
        (B, C, c, b, (0, 1, 0)),
        (C, D, d, c, (0, 1, 0)),
        (D, A, a, d, (0, 1, 0)),
        (fa, a, d, fd, (1, 0, 0)),  # pocket walls, facing into the pocket
        (fb, fc, c, b, (-1, 0, 0)),
        (fa, fb, b, a, (0, 0, 1)),
        (fd, d, c, fc, (0, 0, -1)),
        (fa, fd, fc, fb, (0, 1, 0)),  # pocket floor
    ]
    def normal(t):
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = t
        e1 = (x1 - x0, y1 - y0, z1 - z0)
        e2 = (x2 - x0, y2 - y0, z2 - z0)
        return (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
    tris = []
    for p, q, r, s, want in quads:
        for t in ([p, q, r], [p, r, s]):
            n = normal(t)
            if sum(n[i] * want[i] for i in range(3)) < 0:
                t = [t[0], t[2], t[1]]
            tris.append(t)
    with open(path, "wb") as f:
        f.write(b"sphonic trough, mm".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        for t in tris:
            n = normal(t)
            norm = math.sqrt(sum(c * c for c in n))
            f.write(struct.pack("<3f", *(c / norm for c in n)))
            for v in t:
                f.write(struct.pack("<3f", *v))
            f.write(struct.pack("<H", 0))

def chirp(path, rate=48000, duration=0.004, edge=0.0005, f0=2000.0, f1=6000.0):
    n = int(round(duration * rate))
    frames = bytearray()
    for k in range(n):
        t = k / rate
        phase = 2 * math.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t)
        w = 1.0
        if t < edge:
            w = 0.5 * (1 - math.cos(math.pi * t / edge))
        elif t > duration - edge:
            w = 0.5 * (1 - math.cos(math.pi * (duration - t) / edge))
        frames += struct.pack("<h", int(round(0.9 * 32767 * w * math.sin(phase))))
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(bytes(frames))

trough("scenes/assets/trough.stl")
chirp("scenes/assets/chirp.wav")
