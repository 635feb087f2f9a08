#!/usr/bin/env python3
"""Standalone statistics for a Gmsh ASCII mesh (MSH 2.2 or 4.1).

Prints the node count (nodes used by a triangle or quadrilateral, and all
nodes listed), the triangle (type 2) and quadrilateral (type 3) counts, the
orientation of those cells (signed area > 0: counter-clockwise), the smallest
and largest cell edge, and optionally the largest edge lying wholly within a
distance of a polyline (both end points within DIST of it), or within a box
(both end points inside it).

  python3 mesh_stats.py FILE.msh [--polyline x1,y1 x2,y2 ... --dist D]
                                 [--box xmin,ymin,xmax,ymax]

Units are those of the file (mm for the project's meshes). Only the Python
standard library is used.
"""
import math
import sys


def read_msh(path):
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    version = None
    nodes = {}
    cells = []  # (tag, type, [node tags])
    other = {}
    n = len(lines)

    def nxt():
        nonlocal i
        while i < n and lines[i].strip() == "":
            i += 1
        if i >= n:
            raise ValueError("%s: unexpected end of file" % path)
        s = lines[i]
        i += 1
        return s

    while i < n:
        s = lines[i].strip()
        i += 1
        if s == "$MeshFormat":
            tok = nxt().split()
            version = tok[0]
            if tok[1] != "0":
                raise ValueError("%s: binary file not supported" % path)
            if not (version.startswith("2") or version.startswith("4.1")):
                raise ValueError("%s: MSH version %s not supported" % (path, version))
        elif s == "$Nodes":
            if version.startswith("2"):
                count = int(nxt().split()[0])
                for _ in range(count):
                    t = nxt().split()
                    nodes[int(t[0])] = (float(t[1]), float(t[2]), float(t[3]))
            else:
                nb, count, _, _ = (int(x) for x in nxt().split())
                for _ in range(nb):
                    dim, ent, param, m = (int(x) for x in nxt().split())
                    tags = [int(nxt()) for _ in range(m)]
                    for t in tags:
                        c = nxt().split()
                        nodes[t] = (float(c[0]), float(c[1]), float(c[2]))
        elif s == "$Elements":
            if version.startswith("2"):
                count = int(nxt().split()[0])
                for _ in range(count):
                    t = [int(x) for x in nxt().split()]
                    ntag = t[2]
                    cells.append((t[0], t[1], t[3 + ntag:]))
            else:
                nb, count, _, _ = (int(x) for x in nxt().split())
                for _ in range(nb):
                    dim, ent, etype, m = (int(x) for x in nxt().split())
                    for _ in range(m):
                        t = [int(x) for x in nxt().split()]
                        cells.append((t[0], etype, t[1:]))
        elif s.startswith("$") and not s.startswith("$End"):
            other[s] = other.get(s, 0) + 1
    if version is None:
        raise ValueError("%s: no $MeshFormat" % path)
    return version, nodes, cells


def seg_dist(p, a, b):
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
    qx, qy = ax + t * dx, ay + t * dy
    return math.hypot(p[0] - qx, p[1] - qy)


def poly_dist(p, poly):
    if len(poly) == 1:
        return math.hypot(p[0] - poly[0][0], p[1] - poly[0][1])
    return min(seg_dist(p, poly[k], poly[k + 1]) for k in range(len(poly) - 1))


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        print(__doc__)
        return 2
    path = argv[1]
    poly, dist, box = [], None, None
    k = 2
    while k < len(argv):
        if argv[k] == "--polyline":
            k += 1
            while k < len(argv) and not argv[k].startswith("--"):
                x, y = argv[k].split(",")
                poly.append((float(x), float(y)))
                k += 1
        elif argv[k] == "--box" and k + 1 < len(argv):
            box = [float(v) for v in argv[k + 1].split(",")]
            if len(box) != 4 or box[0] >= box[2] or box[1] >= box[3]:
                raise SystemExit("--box: xmin,ymin,xmax,ymax with xmin < xmax, ymin < ymax")
            k += 2
        elif argv[k] == "--dist":
            dist = float(argv[k + 1])
            k += 2
        else:
            raise SystemExit("unknown argument " + argv[k])

    version, nodes, cells = read_msh(path)
    tri = [c for c in cells if c[1] == 2]
    quad = [c for c in cells if c[1] == 3]
    types = {}
    for c in cells:
        types[c[1]] = types.get(c[1], 0) + 1
    used = set()
    edges = set()
    ccw = cw = 0
    maxz = 0.0
    for _, _, nd in tri + quad:
        used.update(nd)
        area = 0.0
        for j in range(len(nd)):
            a, b = nd[j], nd[(j + 1) % len(nd)]
            edges.add((min(a, b), max(a, b)))
            pa, pb = nodes[a], nodes[b]
            area += pa[0] * pb[1] - pb[0] * pa[1]
        if area > 0:
            ccw += 1
        else:
            cw += 1
    for t in used:
        maxz = max(maxz, abs(nodes[t][2]))
    edges = sorted(edges)
    lens = []
    for a, b in edges:
        pa, pb = nodes[a], nodes[b]
        lens.append(math.hypot(pa[0] - pb[0], pa[1] - pb[1]))
    if not lens:
        print("file          %s" % path)
        print("format        MSH %s ASCII" % version)
        print("element types %s" % ", ".join("%d:%d" % kv for kv in sorted(types.items())))
        print("no triangle or quadrilateral (%d nodes listed)" % len(nodes))
        return 1
    xs = [nodes[t][0] for t in used]
    ys = [nodes[t][1] for t in used]
    print("file          %s" % path)
    print("format        MSH %s ASCII" % version)
    print("nodes         %d used by cells (%d listed)" % (len(used), len(nodes)))
    print("element types %s" % ", ".join("%d:%d" % kv for kv in sorted(types.items())))
    print("triangles     %d" % len(tri))
    print("quads         %d" % len(quad))
    print("orientation   %d counter-clockwise, %d clockwise" % (ccw, cw))
    print("max |z|       %g" % maxz)
    print("bbox          x [%.6g, %.6g]  y [%.6g, %.6g]" % (min(xs), max(xs), min(ys), max(ys)))
    print("edges         %d" % len(lens))
    print("min edge      %.6g" % min(lens))
    print("max edge      %.6g" % max(lens))
    if poly:
        d = 0.0 if dist is None else dist
        near = {}
        for t in used:
            near[t] = poly_dist(nodes[t], poly) <= d
        sel = [L for (a, b), L in zip(edges, lens) if near[a] and near[b]]
        if sel:
            print("near polyline %d edges wholly within %g: max edge %.6g, min edge %.6g"
                  % (len(sel), d, max(sel), min(sel)))
        else:
            print("near polyline no edge wholly within %g" % d)
    if box:
        def inside(t):
            x, y = nodes[t][0], nodes[t][1]
            return box[0] <= x <= box[2] and box[1] <= y <= box[3]
        sel = [L for (a, b), L in zip(edges, lens) if inside(a) and inside(b)]
        where = "[%g, %g] x [%g, %g]" % (box[0], box[2], box[1], box[3])
        if sel:
            print("in box        %d edges wholly within %s: max edge %.6g, min edge %.6g"
                  % (len(sel), where, max(sel), min(sel)))
        else:
            print("in box        no edge wholly within %s" % where)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
