#!/usr/bin/env python3
"""Prints the node tree of a binary FBX file (stdlib only).

Usage: tools/fbx_dump.py FILE.fbx [--max-array N] [--max-depth D] [--full]

Each node prints as `Name: prop, prop, ...` indented by depth; scalar
properties print their type code and value, strings are shown with the FBX
"\\x00\\x01" name/class separator written as "::", raw (R) properties and
arrays print their length and the first N values (decompressing
zlib-encoded arrays). Used to compare closecap's FBX writer
(stages/export/fbx_writer.cpp) with Blender- and assimp-written files.
Handles FBX 7.x binaries, both 32-bit (< 7500) and 64-bit (>= 7500) records.
"""
import argparse
import struct
import sys
import zlib

MAGIC = b"Kaydara FBX Binary  \x00"

ARRAY_FORMATS = {"f": ("f", 4), "d": ("d", 8), "l": ("q", 8), "i": ("i", 4), "b": ("?", 1)}
SCALAR_FORMATS = {"C": ("?", 1), "Y": ("h", 2), "I": ("i", 4), "L": ("q", 8), "F": ("f", 4), "D": ("d", 8)}


class Node:
    def __init__(self, name, props, children, offset, end):
        self.name, self.props, self.children, self.offset, self.end = name, props, children, offset, end


def read_props(data, pos, count):
    props = []
    for _ in range(count):
        code = chr(data[pos])
        pos += 1
        if code in SCALAR_FORMATS:
            fmt, size = SCALAR_FORMATS[code]
            props.append((code, struct.unpack_from("<" + fmt, data, pos)[0]))
            pos += size
        elif code in ARRAY_FORMATS:
            length, encoding, clen = struct.unpack_from("<III", data, pos)
            pos += 12
            blob = data[pos:pos + clen]
            pos += clen
            if encoding == 1:
                blob = zlib.decompress(blob)
            fmt, size = ARRAY_FORMATS[code]
            if len(blob) != length * size:
                raise ValueError("array %s: %d bytes for %d elements" % (code, len(blob), length))
            props.append((code, list(struct.unpack("<%d%s" % (length, fmt), blob)), encoding))
        elif code in "SR":
            (length,) = struct.unpack_from("<I", data, pos)
            pos += 4
            props.append((code, bytes(data[pos:pos + length])))
            pos += length
        else:
            raise ValueError("unknown property type %r at offset %d" % (code, pos - 1))
    return props, pos


def read_node(data, pos, wide):
    start = pos
    if wide:
        end, nprops, plen = struct.unpack_from("<QQQ", data, pos)
        pos += 24
        null_len = 25
    else:
        end, nprops, plen = struct.unpack_from("<III", data, pos)
        pos += 12
        null_len = 13
    name_len = data[pos]
    pos += 1
    if end == 0:  # null record
        return None, start + null_len
    name = data[pos:pos + name_len].decode("utf-8", "replace")
    pos += name_len
    props, after = read_props(data, pos, nprops)
    if after - pos != plen:
        raise ValueError("node %s at %d: property_list_len %d but %d bytes" % (name, start, plen, after - pos))
    pos = after
    children = []
    while pos < end:
        child, pos = read_node(data, pos, wide)
        if child is None:
            break
        children.append(child)
    if pos != end:
        raise ValueError("node %s at %d: end_offset %d but content ends at %d" % (name, start, end, pos))
    return Node(name, props, children, start, end), pos


def parse(data):
    if not data.startswith(MAGIC):
        raise ValueError("not a binary FBX")
    (version,) = struct.unpack_from("<I", data, 23)
    wide = version >= 7500
    pos = 27
    nodes = []
    while pos < len(data):
        node, pos = read_node(data, pos, wide)
        if node is None:
            break
        nodes.append(node)
    return version, nodes, pos


def fmt_prop(p, max_array):
    code = p[0]
    if code in ARRAY_FORMATS:
        values = p[1]
        shown = ", ".join(("%.6g" % v) if isinstance(v, float) else str(v) for v in values[:max_array])
        more = ", ..." if len(values) > max_array else ""
        enc = " zlib" if p[2] == 1 else ""
        return "%s[%d%s] {%s%s}" % (code, len(values), enc, shown, more)
    if code == "S":
        return 'S"%s"' % p[1].replace(b"\x00\x01", b"::").decode("utf-8", "replace")
    if code == "R":
        return "R[%d]" % len(p[1])
    if code in "FD":
        return "%s%.9g" % (code, p[1])
    return "%s%s" % (code, p[1])


def dump(node, depth, args, out):
    if args.max_depth is not None and depth > args.max_depth:
        return
    props = ", ".join(fmt_prop(p, args.max_array) for p in node.props)
    out.write("%s%s: %s\n" % ("  " * depth, node.name, props))
    for c in node.children:
        dump(c, depth + 1, args, out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--max-array", type=int, default=8, help="array values shown (default 8)")
    ap.add_argument("--max-depth", type=int, default=None)
    ap.add_argument("--full", action="store_true", help="show whole arrays")
    args = ap.parse_args()
    if args.full:
        args.max_array = 1 << 62
    with open(args.file, "rb") as f:
        data = f.read()
    version, nodes, end = parse(data)
    out = sys.stdout
    out.write("FBX binary version %d, %d top-level nodes, %d bytes (footer %d bytes)\n"
              % (version, len(nodes), len(data), len(data) - end))
    for n in nodes:
        dump(n, 0, args, out)


if __name__ == "__main__":
    main()
