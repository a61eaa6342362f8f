#!/usr/bin/env python3
"""Writes the fuzz seed corpora (fuzz/corpus/<target>/): small, valid inputs of every kind the
parsers read, so that libFuzzer starts from deep inside each format. Run from the repository
root: `python3 fuzz/make_seeds.py`. Nothing here is copied from ../shared."""
import json, os, struct, zlib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def out(target, name, data):
    d = os.path.join(ROOT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


# --- PCD ---------------------------------------------------------------------------------
W, H = 4, 3
pts = [(0.01 * x, 0.02 * y, 0.5 + 0.01 * x, (x * 40) << 16 | (y * 60) << 8 | 7, x + y)
       for y in range(H) for x in range(W)]


def rgb_float(rgb):
    return struct.unpack("<f", struct.pack("<I", rgb))[0]


def pcd_header(fields, sizes, types, data, width=W, height=H):
    return (f"# .PCD v0.7 - fuzz seed\nVERSION 0.7\nFIELDS {' '.join(fields)}\n"
            f"SIZE {' '.join(map(str, sizes))}\nTYPE {' '.join(types)}\n"
            f"COUNT {' '.join('1' for _ in fields)}\nWIDTH {width}\nHEIGHT {height}\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {width * height}\nDATA {data}\n")


def lzf_literals(b):
    """LZF stream of literal runs only (valid, no back references)."""
    o = bytearray()
    for i in range(0, len(b), 32):
        chunk = b[i:i + 32]
        o.append(len(chunk) - 1)
        o += chunk
    return bytes(o)


fields, sizes, types = ["x", "y", "z", "rgb", "label"], [4, 4, 4, 4, 4], ["F", "F", "F", "F", "U"]
ascii_body = "".join(f"{x} {y} {z} {rgb_float(c)!r} {l}\n" for x, y, z, c, l in pts)
out("pcd", "ascii.pcd", pcd_header(fields, sizes, types, "ascii") + ascii_body)
out("pcd", "ascii_nan.pcd", pcd_header(["x", "y", "z"], [4, 4, 4], ["F", "F", "F"], "ascii")
    + "nan nan nan\n" * (W * H))
binary = b"".join(struct.pack("<fffIi", x, y, z, c, l) for x, y, z, c, l in pts)
out("pcd", "binary.pcd", pcd_header(fields, sizes, types, "binary").encode() + binary)
# binary_compressed: the fields' columns one after another (structure of arrays), LZF.
cols = b"".join(
    b"".join(struct.pack("<" + t, p[i]) for p in pts)
    for i, t in enumerate(["f", "f", "f", "I", "i"]))
comp = lzf_literals(cols)
out("pcd", "binary_compressed.pcd", pcd_header(fields, sizes, types, "binary_compressed").encode()
    + struct.pack("<II", len(comp), len(cols)) + comp)
out("pcd", "xyz_double.pcd", pcd_header(["x", "y", "z"], [8, 8, 8], ["F", "F", "F"], "binary").encode()
    + b"".join(struct.pack("<ddd", x, y, z) for x, y, z, _, _ in pts))
out("pcd", "unorganized.pcd", pcd_header(["x", "y", "z"], [4, 4, 4], ["F", "F", "F"], "ascii",
                                         width=W * H, height=1)
    + "".join(f"{x} {y} {z}\n" for x, y, z, _, _ in pts))

# --- recordings (.xrec, docs/recording-format.md) -----------------------------------------
RW, RH = 8, 6


def zz16(d):
    d = ((d + 0x8000) & 0xFFFF) - 0x8000
    return ((d << 1) ^ (d >> 15)) & 0xFFFF


def zz8(d):
    d = ((d + 0x80) & 0xFF) - 0x80
    return ((d << 1) ^ (d >> 7)) & 0xFF


def pack(values):
    o = bytearray()
    for i in range(0, len(values), 32):
        block = values[i:i + 32] + [0] * (32 - len(values[i:i + 32]))
        width = max(block).bit_length()
        o.append(width)
        acc, bits = 0, 0
        for v in block:
            acc |= v << bits
            bits += width
            while bits >= 8:
                o.append(acc & 0xFF)
                acc >>= 8
                bits -= 8
    return bytes(o)


def up_residuals(vals, stride, left, zz):
    r = []
    for i, v in enumerate(vals):
        if i < stride:
            p = vals[i - left] if i >= left else 0
        else:
            p = vals[i - stride]
        r.append(zz(v - p))
    return r


def left_residuals_depth(d, w):
    r = []
    for i, v in enumerate(d):
        p = d[i - 1] if i % w else (d[i - w] if i >= w else 0)
        r.append(zz16(v - p))
    return r


def left_residuals_color(c, w):
    s = 3 * w
    return bytes(((v - (c[i - 3] if i % s >= 3 else (c[i - s] if i >= s else 0))) & 0xFF)
                 for i, v in enumerate(c))


def raw_deflate(b):
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    return c.compress(b) + c.flush()


def recording(codec, frames=2, color=True, version=2):
    hdr = {"device": "fuzz seed", "depth_width": RW, "depth_height": RH,
           "color_width": RW if color else 0, "color_height": RH if color else 0,
           "intrinsics": {"fx": 6.5, "fy": 6.5, "cx": 3.5, "cy": 2.5}, "fps": 30.0,
           "flags": 3 if color else 1,
           "created": {"by": "fuzz/make_seeds.py", "unix_time_s": 0, "source": "seed"}}
    js = json.dumps(hdr, separators=(",", ":")).encode()
    pre = b"XTIONREC" + struct.pack("<II", version, len(js)) + js
    b = pre + struct.pack("<I", zlib.crc32(pre))
    for k in range(frames):
        depth = [0 if (i * 7 + k) % 11 == 0 else 800 + i % RW * 3 + k for i in range(RW * RH)]
        col = [(i * 5 + k * 3) % 256 for i in range(RW * RH * 3)]
        if codec == 1:
            dp = b"".join(struct.pack("<H", d) for d in depth)
            cp = bytes(col)
        elif codec == 2:
            r = left_residuals_depth(depth, RW)
            dp = raw_deflate(bytes(v & 0xFF for v in r) + bytes(v >> 8 for v in r))
            cp = raw_deflate(left_residuals_color(col, RW))
        else:
            dp = pack(up_residuals(depth, RW, 1, zz16))
            cp = pack(up_residuals(col, 3 * RW, 3, zz8))
        if not color:
            cp = b""
        flags = 3 if color else 1
        rec = (b"XFRM" + struct.pack("<QQI", 10 + k, 1000 + 33333 * k, flags)
               + bytes([codec, codec if color else 0, 0, 0]) + struct.pack("<II", len(dp), len(cp)))
        body = rec + dp + cp
        b += body + struct.pack("<I", zlib.crc32(body))
    return b


out("recording", "pack.xrec", recording(3))
out("recording", "deflate_v1.xrec", recording(2, version=1))
out("recording", "raw.xrec", recording(1))
out("recording", "pack_depth_only.xrec", recording(3, color=False))
out("recording", "header_only.xrec", recording(3, frames=0))
cut = recording(3, frames=3)
out("recording", "cut_off.xrec", cut[:len(cut) - 17])

# --- configuration -----------------------------------------------------------------------
cfg_dir = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "config", "xtiond.toml")
with open(cfg_dir) as f:
    out("config", "defaults.toml", f.read())
out("config", "small.toml", '[camera]\nuri = "fixtures/table.xrec?drop_every=3"\nrealtime = false\n'
    '[segment]\nvoxel_leaf = 0.004\nplane_mode = "single"\n[ipc]\nprefix = "x"\n')
out("config", "set_line.toml", "segment.cluster_tolerance = 0.03\n")
out("config", "arrays.toml", "[segment]\ncrop_min = [-1, -1, 0.1]\ncrop_max = [1.0, 1.0, 2]\n"
    "[classify]\nmodel = \"m.json\"\nthreshold = 0.7\n[track]\ngate = 0.1\n")
out("config", "bad_key.toml", "[camera]\nfps = 30\nframerate = 25\n")
