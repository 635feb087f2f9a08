#!/usr/bin/env python3
"""Regenerates the hostile corpus bad_*.msh (except bad_tri6.msh, which gmsh
writes, see README.md) from disc_r2.msh, and disc_r5_clockwise.msh from
disc_r5.msh, then prints the 1-based line number of each file's first
offending line. Run from this folder: python3 make_bad.py
"""
import math

BASE = "disc_r2.msh"


def read(path):
    with open(path) as f:
        return f.read().split("\n")[:-1]  # the file ends with a newline


def write(path, lines):
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


base = read(BASE)
n_nodes_at = base.index("$Nodes") + 1          # index of the node count line
n_nodes = int(base[n_nodes_at])
node_line = {}                                  # tag -> index in base
coords = {}
for k in range(n_nodes_at + 1, n_nodes_at + 1 + n_nodes):
    t = base[k].split()
    node_line[int(t[0])] = k
    coords[int(t[0])] = (float(t[1]), float(t[2]))
n_el_at = base.index("$Elements") + 1
n_el = int(base[n_el_at])
el_line = {}                                    # tag -> index
tri = {}                                        # tag -> node tags
wall_nodes = set()
for k in range(n_el_at + 1, n_el_at + 1 + n_el):
    t = [int(x) for x in base[k].split()]
    el_line[t[0]] = k
    nd = t[3 + t[2]:]
    if t[1] == 2:
        tri[t[0]] = nd
    elif t[1] == 1:
        wall_nodes.update(nd)
assert base[n_el_at + 1 + n_el] == "$EndElements"

interior_nodes = sorted(t for t in coords if t not in wall_nodes)
interior_tris = sorted(e for e, nd in tri.items() if not (set(nd) & wall_nodes))


def elem(tag, nodes):
    t = base[el_line[tag]].split()
    ntag = int(t[2])
    return " ".join(t[:3 + ntag] + [str(x) for x in nodes])


report = []


def emit(name, lines, bad_index, reason):
    write(name, lines)
    report.append((name, bad_index + 1, reason))


# bad_truncated: cut after the element line of the middle triangle.
mid = sorted(tri)[len(tri) // 2]
cut = el_line[mid] + 1
emit("bad_truncated.msh", base[:cut], cut,
     "end of file inside $Elements after element %d (line %d, the file's last); "
     "%d of %d elements listed, no $EndElements" % (mid, cut, mid, n_el))

# bad_node_ref: a triangle names node max+1.
e = interior_tris[len(interior_tris) // 3]
missing = max(coords) + 1
lines = list(base)
nd = list(tri[e])
nd[1] = missing
lines[el_line[e]] = elem(e, nd)
emit("bad_node_ref.msh", lines, el_line[e],
     "element %d references node %d, which does not exist (nodes 1..%d)" % (e, missing, max(coords)))

# bad_inverted: one interior triangle with its last two nodes swapped.
e = interior_tris[len(interior_tris) // 2]
lines = list(base)
nd = tri[e]
lines[el_line[e]] = elem(e, [nd[0], nd[2], nd[1]])
emit("bad_inverted.msh", lines, el_line[e],
     "element %d (nodes %d %d %d swapped to %d %d %d) is clockwise in a counter-clockwise mesh"
     % (e, nd[0], nd[1], nd[2], nd[0], nd[2], nd[1]))

# bad_degenerate: one interior triangle with two equal node tags.
e = interior_tris[2 * len(interior_tris) // 3]
lines = list(base)
nd = tri[e]
lines[el_line[e]] = elem(e, [nd[0], nd[1], nd[1]])
emit("bad_degenerate.msh", lines, el_line[e],
     "element %d has node %d twice (%d %d %d): zero area" % (e, nd[1], nd[0], nd[1], nd[1]))


def node_edit(name, tag, field, value, reason):
    lines = list(base)
    t = base[node_line[tag]].split()
    t[field] = value(t[field])
    lines[node_line[tag]] = " ".join(t)
    emit(name, lines, node_line[tag], reason % tag)


node_edit("bad_nan.msh", interior_nodes[len(interior_nodes) // 4], 1, lambda s: "nan",
          "node %d has x = nan")
node_edit("bad_text.msh", interior_nodes[len(interior_nodes) // 2], 2, lambda s: s + "x",
          "node %d has a non-numeric y token (its value with an 'x' appended)")
node_edit("bad_3d.msh", interior_nodes[3 * len(interior_nodes) // 4], 3, lambda s: "0.5",
          "node %d has z = 0.5 (not a plane mesh)")

# bad_binary / bad_version: the $MeshFormat line.
fmt = base.index("$MeshFormat") + 1
lines = list(base)
lines[fmt] = "2.2 1 8"
emit("bad_binary.msh", lines, fmt, "$MeshFormat file-type 1 (binary); only ASCII is read")
lines = list(base)
lines[fmt] = "3.0 0 8"
emit("bad_version.msh", lines, fmt, "$MeshFormat version 3.0 (only 2.2 and 4.1 are read)")

# bad_empty: a well-formed file with no nodes and no elements.
empty = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat",
         "$Nodes", "0", "$EndNodes", "$Elements", "0", "$EndElements"]
emit("bad_empty.msh", empty, 4,
     "$Nodes count 0 (and line 8: $Elements count 0): no nodes, no cells")

# bad_count: the node count says 5 more than listed.
lines = list(base)
lines[n_nodes_at] = str(n_nodes + 5)
end_nodes = base.index("$EndNodes")
emit("bad_count.msh", lines, end_nodes,
     "$Nodes count (line %d) says %d but %d are listed: $EndNodes where node %d was expected"
     % (n_nodes_at + 1, n_nodes + 5, n_nodes, n_nodes + 1))

# bad_overlap: an interior triangle repeated as a new last element.
e = interior_tris[len(interior_tris) // 4]
new_tag = max(el_line) + 1
lines = list(base)
lines[n_el_at] = str(n_el + 1)
k = n_el_at + 1 + n_el
lines.insert(k, elem(e, tri[e]).replace(str(e), str(new_tag), 1))
assert lines[k].split()[0] == str(new_tag)
emit("bad_overlap.msh", lines, k,
     "element %d repeats element %d (line %d, nodes %s): its edges are shared by more than two cells"
     % (new_tag, e, el_line[e] + 1, " ".join(map(str, tri[e]))))

# disc_r5_clockwise: every triangle's node order reversed.
src = read("disc_r5.msh")
a = src.index("$Elements") + 1
out = list(src)
for k in range(a + 1, a + 1 + int(src[a])):
    t = src[k].split()
    if t[1] == "2":
        ntag = int(t[2])
        out[k] = " ".join(t[:3 + ntag] + t[3 + ntag:][::-1])
write("disc_r5_clockwise.msh", out)

for name, line, reason in report:
    print("%-20s line %4d  %s" % (name, line, reason))
