#!/usr/bin/python3
"""Hostile scenario corpus: malformed and extreme scenarios through the CLI.

Generates well over 500 scenarios from the shipped ones (scenarios/*.toml, run
for a few steps) and runs each through `marangoni simulate` or `marangoni mpc`
with `-o <tmpdir>/out.h5 -q`, two at a time, each limited to 10 s of wall time
and 2 GB of address space. The mutations:

  numeric     every numeric key (the shipped ones and the documented optional
              ones) set to nan, inf, -inf, 0, -0.0, 1e308, -1e308, 1e-308, 5e-324
              (arrays: their first number)
  wrong_type  every key set to one of: a string, a boolean, an array, a table,
              a date (in turn, never its own type)
  deleted     every required key and every required table removed
  duplicate   a key, or a table header, given twice
  unknown     an unknown key in every table, a near-typo, an unknown table
  nesting     a table header of 35,000 parts, a dotted key of 50,000 parts,
              30,000 nested arrays or inline tables
  oversized   100 MB of comment; a 100 MB string
  nul         NUL bytes in the scenario
  csv         program.file / path.file naming /dev/zero, a FIFO, a directory,
              a file with a 100 MB line, NUL bytes, nan, a missing file, ...
  reported    the cases reported in issue 11 (on the shipped durations)

What every case must do (the contract of README "Scenario format"):
  - no death by a signal (crash) and no timeout (hang); exit code 0, 1 or 2;
  - exit 2: the first stderr line is `marangoni <cmd>: FILE[:LINE]: KEY: MESSAGE`
    with KEY a key path of the input (or the required key it lacks), or
    `FILE[:LINE]: MESSAGE` with a documented message (TOML syntax, size, depth);
  - exit != 0: neither the archive nor a `*.partial-*` file is left behind;
  - exit 0 only where every mutated value lies in its key's documented range:
    nan, +-inf and +-1e308 never; 0, -0.0, 1e-308 and 5e-324 only on keys whose
    range includes 0 (or that are coordinates); a wrong type, a missing or
    unknown key, never. Then every dataset and /summary attribute is finite
    and /summary steps > 0;
  - families whose input is malformed as a file (wrong_type, deleted,
    duplicate, unknown, nesting, oversized, nul, csv) and the reported cases
    must exit 2: a bad input, not a runtime failure;
  - a run that fails (exit != 0) peaks below 300 MB of resident memory: a
    hostile input is refused before it is read or allocated, not after;
  - stderr stays under 64 KiB (an error message must not echo a 100 MB line).

Usage:
  tests/hostile_corpus.py [MARANGONI] [--jobs 2] [--timeout 10] [--filter REGEX]
                          [--failures-only] [--all] [--list] [--keep DIR] [--budget 420]
MARANGONI defaults to build/app/marangoni. Exits 1 when any case fails.
"""

import argparse
import concurrent.futures
import copy
import datetime
import math
import os
import re
import resource
import shutil
import subprocess
import signal
import sys
import tempfile
import threading
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, "scenarios")
STDERR_LIMIT = 64 * 1024
FAILED_RUN_RSS = 300 << 20  # bytes
ADDRESS_SPACE = 2 << 30  # bytes
BIG = 100 * 1000 * 1000  # bytes, the oversized inputs

# The base scenarios: the command and the duration they run for here
# (a few plant steps; None keeps the shipped duration).
BASES = {
    "exp3_fixed_spot": ("simulate", 0.05),
    "appA_moving_line": ("simulate", 0.05),
    "appA_moving_line_fe": ("simulate", 0.05),
    "appA_moving_line_spectral": ("simulate", 0.05),
    "exp1_tracked": ("simulate", 0.05),
    "tab4_1_gantry_corner": ("simulate", 0.05),
    "paper_tab1_line": ("simulate", 0.05),
    "sec4_4_pulse_sum_mpc": ("mpc", 0.1),
    "sec4_5_fe_mpc": ("mpc", 0.05),
    "sec4_5_fe_mpc_gantry": ("mpc", 0.05),
    "sec4_5_spectral_mpc": ("mpc", 0.05),
    "sec4_5_rig": ("mpc", 0.05),
}

# Documented optional numeric keys the shipped files leave out, added (at a
# valid value) to one base each so that they are mutated too.
OPTIONAL_NUMERIC = {
    "appA_moving_line": {"program.on": 0.0, "program.off": 100.0, "program.stop": 100.0},
    "tab4_1_gantry_corner": {"program.start": 0.0, "gantry.position_gain": 100.0},
    "appA_moving_line_spectral": {"thermal.modes": [0, 0]},
    "sec4_4_pulse_sum_mpc": {
        "mpc.target": 5e-3, "mpc.target_scale": 1e-3, "mpc.temperature_limit": 10.0,
        "mpc.temperature_weight": 1.0, "mpc.domain_weight": 0.0, "mpc.threads": 1,
        "mpc.search.tol_mesh": 1e-7, "mpc.search.tol_fun": 0.0, "mpc.search.search_points": 0,
        "output.record_every": 1},
    "sec4_5_rig": {"hardware.laser_pin": 9},
}

# Each numeric key's documented range (README "Scenario format"):
#   pos > 0, nonneg >= 0, any finite, coord a position (any finite; the
#   geometry checks decide), int:LO:HI an integer, nonzero finite and != 0,
#   ZERO_OK lists the ranges that contain 0.
RANGES = {
    "liquid.density": "pos", "liquid.specific_heat": "pos", "liquid.conductivity": "pos",
    "liquid.thickness": "pos", "liquid.absorption": "pos",
    "droplet.mass": "pos", "droplet.thermal_gain": "any", "droplet.drag": "pos",
    "droplet.position": "coord", "droplet.velocity": "any",
    "laser.max_power": "pos", "laser.radius": "pos",
    "gantry.mass": "pos", "gantry.friction": "nonneg", "gantry.gain": "pos",
    "gantry.max_current": "pos", "gantry.max_speed": "pos", "gantry.position_gain": "nonneg",
    "gantry.position": "coord",
    "domain.x": "coord", "domain.y": "coord",
    "domain.centre": "coord", "domain.radius": "pos", "domain.element_size": "pos",
    "domain.wall_element_size": "pos", "domain.fine_radius": "nonneg", "domain.scale": "pos",
    "domain.wall_heat_transfer": "nonneg",
    "time.duration": "pos", "time.step": "pos",
    "thermal.element_size": "pos", "thermal.compression_tolerance": "nonneg",
    "thermal.modes": "nonneg", "thermal.forecast_window": "nonneg", "thermal.forecast_spacing": "pos",
    "thermal.forecast_tolerance": "pos",
    "program.power": "nonneg", "program.on": "nonneg", "program.off": "pos",
    "program.position": "coord", "program.velocity": "any", "program.stop": "nonneg",
    "program.points": "coord", "program.speed": "pos",
    "path.points": "coord", "path.fillet_radius": "nonneg",
    "mpc.horizon": "pos", "mpc.step": "pos", "mpc.period": "pos", "mpc.power": "nonneg",
    "mpc.pulses": "int:0:1000000", "mpc.lateral_weight": "nonneg", "mpc.target": "nonneg",
    "mpc.target_scale": "pos", "mpc.temperature_limit": "pos", "mpc.temperature_weight": "nonneg",
    "mpc.domain_weight": "nonneg", "mpc.bounds_margin": "nonneg", "mpc.threads": "int:0:1024",
    "mpc.search.initial_mesh_size": "pos", "mpc.search.tol_mesh": "nonneg",
    "mpc.search.tol_x": "nonneg", "mpc.search.tol_fun": "nonneg",
    "mpc.search.max_iterations": "int:1:1000000",
    "mpc.search.max_function_evaluations": "int:1:100000000",
    "mpc.search.search_points": "int:0:100000",
    "hardware.work_area": "coord", "hardware.axis_scale": "nonzero", "hardware.axis_offset": "any",
    "hardware.laser_pin": "int:0:255", "hardware.feed": "pos", "hardware.target_deadline": "pos",
    "hardware.response_timeout": "pos", "hardware.max_still_on": "pos",
    "output.snapshot_interval": "nonneg", "output.snapshot_grid": "int:2:2000",
    "output.record_every": "int:1:1000000",
}
ZERO_OK = {"nonneg", "any", "coord"}


def numeric_range(key):
    """The range of a key path (program.start is a time for waypoints, a point for a line)."""
    if key == "program.start":
        return None  # decided per base below
    return RANGES.get(key, "any")


# (TOML literal, value) of the numeric mutations.
VALUES = [("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf), ("0", 0), ("-0.0", -0.0),
          ("1e308", 1e308), ("-1e308", -1e308), ("1e-308", 1e-308), ("5e-324", 5e-324)]


def may_accept(rng, literal, value):
    """Whether exit 0 is allowed for `value` on a key of documented range `rng`."""
    if isinstance(value, float) and (math.isnan(value) or math.isinf(value) or abs(value) >= 1e300):
        return False
    if rng.startswith("int:"):
        lo, hi = (int(x) for x in rng.split(":")[1:])
        return isinstance(value, int) and lo <= value <= hi
    if value == 0:  # 0, -0.0
        return rng in ZERO_OK
    if abs(value) < 1e-300:  # 1e-308, 5e-324: only where they stand for 0
        return rng in ZERO_OK
    return True


# ---- A TOML writer for what the bases hold, plus raw text ------------------

class Raw:
    """TOML text written as is (a literal, a date, a deep nest)."""

    def __init__(self, text):
        self.text = text


def toml_value(v):
    if isinstance(v, Raw):
        return v.text
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        out = '"'
        for c in v:
            if c in '"\\':
                out += "\\" + c
            elif ord(c) < 0x20 or c == "\x7f":
                out += "\\u%04x" % ord(c)
            else:
                out += c
        return out + '"'
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def is_table(v):
    return isinstance(v, dict)


def emit(doc, extra=None, prefix=""):
    """TOML text of `doc`; extra[table path] = lines appended inside that table."""
    extra = extra or {}
    lines = []
    for k, v in doc.items():
        if not is_table(v):
            lines.append(f"{k} = {toml_value(v)}")
    lines += extra.get(prefix, [])
    for k, v in doc.items():
        if is_table(v):
            path = f"{prefix}.{k}" if prefix else k
            lines.append("")
            lines.append(f"[{path}]")
            lines.append(emit(v, extra, path))
    return "\n".join(lines)


def get(doc, path):
    for p in path.split("."):
        doc = doc[p]
    return doc


def has(doc, path):
    try:
        get(doc, path)
        return True
    except (KeyError, TypeError):
        return False


def put(doc, path, value):
    parts = path.split(".")
    for p in parts[:-1]:
        doc = doc.setdefault(p, {})
    doc[parts[-1]] = value


def delete(doc, path):
    parts = path.split(".")
    for p in parts[:-1]:
        doc = doc[p]
    del doc[parts[-1]]


def key_paths(doc, prefix=""):
    """Every table and key path of `doc`."""
    out = set()
    for k, v in doc.items():
        path = f"{prefix}.{k}" if prefix else k
        out.add(path)
        if is_table(v):
            out |= key_paths(v, path)
    return out


def leaves(doc, prefix=""):
    out = []
    for k, v in doc.items():
        path = f"{prefix}.{k}" if prefix else k
        if is_table(v):
            out += leaves(v, path)
        else:
            out.append(path)
    return out


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# ---- Cases ---------------------------------------------------------------------

class Case:
    """One scenario to run: text (or a function writing it), files beside it."""

    def __init__(self, family, name, command, doc=None, text=None, writer=None, files=None,
                 may_accept=False, must_exit_2=False, keys=None, missing=None, key_pattern=None):
        self.family = family
        self.name = name
        self.command = command
        self.doc = doc
        self.text = text if text is not None else (emit(doc) + "\n" if doc is not None else None)
        self.writer = writer  # writer(path): for inputs too big to keep in memory
        self.files = files or {}  # name -> bytes, or a function(dir path) making it
        self.may_accept = may_accept
        self.must_exit_2 = must_exit_2
        self.keys = set(keys or ()) | (key_paths(doc) if doc is not None else set())
        self.missing = set(missing or ())  # required key paths removed on purpose
        self.key_pattern = key_pattern  # a regex of further key paths the input holds

    @property
    def id(self):
        return f"{self.family}/{self.name}"


def load_base(name, duration):
    with open(os.path.join(SCENARIOS, name + ".toml"), "rb") as f:
        doc = tomllib.load(f)
    if duration is not None:
        doc["time"]["duration"] = duration
    return doc


def base_files(name):
    """Files a base needs beside it (its CSV)."""
    if name == "exp1_tracked":
        with open(os.path.join(SCENARIOS, "exp1_tracked.csv"), "rb") as f:
            return {"exp1_tracked.csv": f.read()}
    if name == "path_csv":
        return {"path.csv": b"x,y\n2.0e-3,2.5e-3\n8.0e-3,2.5e-3\n12.5e-3,10.3e-3\n"}
    return {}


def bases(short=True):
    out = {}
    for name, (command, duration) in BASES.items():
        doc = load_base(name, duration if short else None)
        if short:
            for key, value in OPTIONAL_NUMERIC.get(name, {}).items():
                put(doc, key, value)
        out[name] = (command, doc)
    # sec4_4 with its path from a CSV file (path.file), for the CSV mutations.
    command, doc = copy.deepcopy(out["sec4_4_pulse_sum_mpc"])
    doc["path"] = {"file": "path.csv", "fillet_radius": 1.0e-3}
    out["path_csv"] = (command, doc)
    return out


def range_of(base_doc, key):
    if key == "program.start":
        return "nonneg" if base_doc["program"]["type"] == "waypoints" else "coord"
    return numeric_range(key)


def first_number_path(v):
    """Index path of the first number inside v (v itself: [])."""
    if is_number(v):
        return []
    if isinstance(v, list) and v:
        sub = first_number_path(v[0])
        return None if sub is None else [0] + sub
    return None


def set_index(v, index, new):
    if not index:
        return new
    v = copy.deepcopy(v)
    inner = v
    for i in index[:-1]:
        inner = inner[i]
    inner[index[-1]] = new
    return v


def numeric_cases(all_bases):
    cases, seen = [], set()
    for base, (command, doc) in all_bases.items():
        for key in leaves(doc):
            index = first_number_path(get(doc, key))
            kind = (key, len(index or []))  # program.start: a time (waypoints) or a point (line)
            if index is None or kind in seen:
                continue
            seen.add(kind)
            rng = range_of(doc, key)
            for literal, value in VALUES:
                mutated = copy.deepcopy(doc)
                put(mutated, key, set_index(get(doc, key), index, Raw(literal)))
                suffix = "".join(f"[{i}]" for i in index)
                cases.append(Case("numeric", f"{base}:{key}{suffix}={literal}", command, mutated,
                                  files=base_files(base), may_accept=may_accept(rng, literal, value)))
    return cases


WRONG_TYPES = [("string", '"oops"'), ("bool", "true"), ("array", "[1.0, 2.0]"),
               ("table", "{ a = 1.0 }"), ("date", "1979-05-27T07:32:00Z")]


def type_of(v):
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    if isinstance(v, dict):
        return "table"
    if isinstance(v, (datetime.date, datetime.time)):
        return "date"
    return "number"


def wrong_type_cases(all_bases):
    """One wrong type per key, taken in turn from WRONG_TYPES so that each type
    meets every kind of key (a process start costs ~0.4 s: not all five)."""
    cases, seen, turn = [], set(), 0
    for base, (command, doc) in all_bases.items():
        for key in leaves(doc):
            own = type_of(get(doc, key))
            if (key, own) in seen:
                continue
            seen.add((key, own))
            kinds = [(k, lit) for k, lit in WRONG_TYPES if k != own or k == "array"]
            for kind, literal in (kinds[turn % len(kinds)],):
                if kind == own:
                    literal = '["a", "b"]'  # an array of the wrong elements
                mutated = copy.deepcopy(doc)
                put(mutated, key, Raw(literal))
                cases.append(Case("wrong_type", f"{base}:{key}={kind}", command, mutated,
                                  files=base_files(base), must_exit_2=True, keys=[key + ".a"]))
            turn += 1
    return cases


# Required keys per base, README "Scenario format" (tables last).
COMMON_REQUIRED = ["liquid.density", "liquid.specific_heat", "liquid.conductivity",
                   "liquid.thickness", "liquid.absorption", "droplet.mass",
                   "droplet.thermal_gain", "droplet.drag", "droplet.position", "laser.max_power",
                   "laser.radius", "domain.x", "domain.y", "time.duration", "time.step",
                   "liquid", "droplet", "laser", "domain", "time"]
REQUIRED = {
    "exp3_fixed_spot": COMMON_REQUIRED + ["program.type", "program.position", "program"],
    "appA_moving_line": ["program.start", "program.velocity"],
    "appA_moving_line_fe": ["thermal.element_size"],
    "appA_moving_line_spectral": ["thermal.element_size"],
    "exp1_tracked": ["program.file"],
    "tab4_1_gantry_corner": ["gantry.mass", "gantry.friction", "gantry.gain", "gantry.max_current",
                             "gantry.max_speed", "program.points", "program.speed"],
    "sec4_4_pulse_sum_mpc": ["path.points", "mpc.horizon", "mpc.step", "path", "mpc"],
    "path_csv": ["path.file"],
}


def deleted_cases(all_bases):
    cases = []
    for base, keys in REQUIRED.items():
        command, doc = all_bases[base]
        for key in keys:
            mutated = copy.deepcopy(doc)
            delete(mutated, key)
            cases.append(Case("deleted", f"{base}:{key}", command, mutated, files=base_files(base),
                              must_exit_2=True, missing=[key]))
    return cases


def duplicate_cases(all_bases):
    cases = []
    for base in ("exp3_fixed_spot",):
        command, doc = all_bases[base]
        for table in [k for k, v in doc.items() if is_table(v)]:
            first = next((k for k, v in doc[table].items() if not is_table(v)), None)
            if first is None:
                continue
            value = toml_value(doc[table][first])
            cases.append(Case("duplicate", f"{base}:{table}.{first}", command, doc,
                              text=emit(doc, {table: [f"{first} = {value}"]}) + "\n",
                              must_exit_2=True))
        text = emit(doc) + "\n\n[liquid]\ndensity = 997.0\n"
        cases.append(Case("duplicate", f"{base}:[liquid] twice", command, doc, text=text,
                          must_exit_2=True))
    command, doc = all_bases["exp3_fixed_spot"]
    text = emit(doc) + "\n\n[droplet.position]\nx = 1.0\n"
    cases.append(Case("duplicate", "exp3_fixed_spot:droplet.position as a table too", command, doc,
                      text=text, must_exit_2=True))
    return cases


def unknown_cases(all_bases):
    cases = []
    for base in ("sec4_5_rig",):
        command, doc = all_bases[base]
        tables = [""] + sorted(p for p in key_paths(doc) if is_table(get(doc, p)))
        for table in tables:
            key = (table + "." if table else "") + "zzz_unknown"
            cases.append(Case("unknown", f"{base}:{key}", command, doc,
                              text=emit(doc, {table: ["zzz_unknown = 1.0"]}) + "\n",
                              keys=[key], must_exit_2=True))
    command, doc = all_bases["exp3_fixed_spot"]
    for table, typo in (("liquid", "densty"), ("droplet", "thermal_gian"), ("time", "stepp")):
        cases.append(Case("unknown", f"exp3_fixed_spot:{table}.{typo}", command, doc,
                          text=emit(doc, {table: [f"{typo} = 1.0"]}) + "\n",
                          keys=[f"{table}.{typo}"], must_exit_2=True))
    text = emit(doc) + "\n\n[bogus]\nx = 1.0\n"
    cases.append(Case("unknown", "exp3_fixed_spot:[bogus]", command, doc, text=text,
                      keys=["bogus", "bogus.x"], must_exit_2=True))
    return cases


def nesting_cases(all_bases):
    command, doc = all_bases["exp3_fixed_spot"]
    body = emit(doc) + "\n"
    specs = [
        ("table header of 35,000 parts", body + "\n[" + ".".join(["a"] * 35000) + "]\nx = 1\n"),
        ("dotted key of 50,000 parts", ".".join(["a"] * 50000) + " = 1\n" + body),
        ("30,000 nested arrays", "a = " + "[" * 30000 + "1" + "]" * 30000 + "\n" + body),
        ("30,000 nested inline tables", "a = " + "{ a = " * 30000 + "1" + " }" * 30000 + "\n" + body),
        ("40 nested arrays", "a = " + "[" * 40 + "1" + "]" * 40 + "\n" + body),
        ("40 nested inline tables", "a = " + "{ a = " * 40 + "1" + " }" * 40 + "\n" + body),
    ]
    return [Case("nesting", name, command, doc, text=text, key_pattern=r"a(\.a)*", must_exit_2=True)
            for name, text in specs]


def oversized_cases(all_bases):
    command, doc = all_bases["exp3_fixed_spot"]
    body = (emit(doc) + "\n").encode()

    def comment(path):
        with open(path, "wb") as f:
            f.write(body + b"#")
            for _ in range(BIG // (1 << 20)):
                f.write(b"x" * (1 << 20))
            f.write(b"\n")

    def description(path):
        with open(path, "wb") as f:
            f.write(b'[meta]\ndescription = "')
            for _ in range(BIG // (1 << 20)):
                f.write(b"x" * (1 << 20))
            f.write(b'"\n' + emit({k: v for k, v in doc.items() if k != "meta"}).encode() + b"\n")

    return [Case("oversized", "100 MB comment", command, doc, writer=comment, must_exit_2=True),
            Case("oversized", "100 MB meta.description", command, doc, writer=description,
                 must_exit_2=True)]


def nul_cases(all_bases):
    command, doc = all_bases["exp3_fixed_spot"]
    body = emit(doc) + "\n"
    specs = [("in a comment", body + "# \x00\n"),
             ("in a key", body.replace("density", "den\x00sity", 1)),
             ("in a number", body.replace("997.0", "99\x007.0", 1)),
             ("in a string", body.replace('name = "', 'name = "\x00', 1))]
    return [Case("nul", name, command, doc, text=text, must_exit_2=True) for name, text in specs]


def hostile_csv(kind, header):
    """Files for one CSV mutation: {name: bytes or maker}, and the file key's value."""
    laser = header.startswith(b"t,")
    cells = [b"0.0", b"0.0", b"0.0", b"0.1"] if laser else [b"2e-3", b"2.5e-3"]
    cells2 = [b"1.0", b"0.0", b"0.0", b"0.1"] if laser else [b"8e-3", b"2.5e-3"]

    def rows(first=None, second=None):  # two valid rows, their first cells replaced
        a = [first or cells[0]] + cells[1:]
        b = [second or cells2[0]] + cells2[1:]
        return b",".join(a) + b"\n" + b",".join(b) + b"\n"

    def fifo(d):
        os.mkfifo(os.path.join(d, "fifo.csv"))

    def directory(d):
        os.mkdir(os.path.join(d, "dir.csv"))

    def long_line(d):
        with open(os.path.join(d, "long.csv"), "wb") as f:
            f.write(header + b"0.")
            for _ in range(BIG // (1 << 20)):
                f.write(b"1" * (1 << 20))
            f.write(b"\n" + rows())

    def loop(d):
        os.symlink("loop.csv", os.path.join(d, "loop.csv"))

    return {
        "/dev/zero": ({}, "/dev/zero"),
        "/dev/null": ({}, "/dev/null"),
        "a FIFO": ({"fifo.csv": fifo}, "fifo.csv"),
        "a directory": ({"dir.csv": directory}, "dir.csv"),
        "a 100 MB line": ({"long.csv": long_line}, "long.csv"),
        "a symlink loop": ({"loop.csv": loop}, "loop.csv"),
        "a missing file": ({}, "missing.csv"),
        "an empty file": ({"empty.csv": b""}, "empty.csv"),
        "NUL in a number": ({"nul.csv": header + rows(first=b"0\x00.0")}, "nul.csv"),
        "NUL in the header": ({"nul.csv": header[:1] + b"\x00" + header[1:] + rows()}, "nul.csv"),
        "nan in a row": ({"nan.csv": header + rows(first=b"nan")}, "nan.csv"),
        "inf in a row": ({"inf.csv": header + rows(second=b"inf")}, "inf.csv"),
    }[kind]


CSV_KINDS = ["/dev/zero", "/dev/null", "a FIFO", "a directory", "a 100 MB line", "a symlink loop",
             "a missing file", "an empty file", "NUL in a number", "NUL in the header",
             "nan in a row", "inf in a row"]


def csv_cases(all_bases):
    cases = []
    for base, key, header in (("exp1_tracked", "program.file", b"t,x,y,power\n"),
                              ("path_csv", "path.file", b"x,y\n")):
        command, doc = all_bases[base]
        for kind in CSV_KINDS:
            files, value = hostile_csv(kind, header)
            mutated = copy.deepcopy(doc)
            put(mutated, key, value)
            cases.append(Case("csv", f"{base}:{key} = {kind}", command, mutated, files=files,
                              must_exit_2=True))
    return cases


def reported_cases():
    """Issue 11's reports, on the shipped durations (a fixed run rejects them at once)."""
    full = bases(short=False)
    cases = []

    def case(base, name, changes):
        command, doc = copy.deepcopy(full[base])
        for key, value in changes.items():
            put(doc, key, value)
        cases.append(Case("reported", f"{base}:{name}", command, doc, files=base_files(base),
                          must_exit_2=True))

    case("appA_moving_line_fe", "thermal.element_size = 1e-21", {"thermal.element_size": 1e-21})
    case("appA_moving_line_fe", "thermal.element_size = 1e-7", {"thermal.element_size": 1e-7})
    case("appA_moving_line_spectral", "thermal.element_size = 2e-6 (50 x 20 mm)",
         {"thermal.element_size": 2e-6})
    case("exp3_fixed_spot", "snapshot_grid = [2000, 2000], snapshot_interval = 1e-9",
         {"output.snapshot_grid": [2000, 2000], "output.snapshot_interval": 1e-9})
    case("exp3_fixed_spot", "time.step = 1e-9", {"time.step": 1e-9})
    case("exp3_fixed_spot", "time.step = 1e-308", {"time.step": 1e-308})
    case("exp3_fixed_spot", "time.duration = 1e308", {"time.duration": 1e308})
    case("appA_moving_line_fe", "domain +-1e300 m",
         {"domain.x": [-1e300, 1e300], "domain.y": [-1e300, 1e300]})
    case("exp3_fixed_spot", "liquid.absorption = 1e308", {"liquid.absorption": 1e308})
    case("exp3_fixed_spot", "droplet.thermal_gain = 1e308", {"droplet.thermal_gain": 1e308})
    case("exp3_fixed_spot", "droplet.velocity = [1e308, 0]", {"droplet.velocity": [1e308, 0.0]})
    case("tab4_1_gantry_corner", "gantry.mass = 1e308", {"gantry.mass": 1e308})
    case("tab4_1_gantry_corner", "gantry.gain = 1e-308", {"gantry.gain": 1e-308})
    case("exp3_fixed_spot", "droplet.mass = 1e-308", {"droplet.mass": 1e-308})
    case("exp3_fixed_spot", "droplet.drag = 1e308", {"droplet.drag": 1e308})
    return cases


def valid_cases(all_bases):
    """The bases themselves (short): they must run and archive finite numbers."""
    return [Case("valid", base, command, doc, files=base_files(base), may_accept=True)
            for base, (command, doc) in all_bases.items()]


def all_cases():
    b = bases()
    return (valid_cases(b) + numeric_cases(b) + wrong_type_cases(b) + deleted_cases(b) +
            duplicate_cases(b) + unknown_cases(b) + nesting_cases(b) + oversized_cases(b) +
            nul_cases(b) + csv_cases(b) + reported_cases())


# ---- Running and checking one case ------------------------------------------

def limit_child():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


DOCUMENTED = re.compile(r"not valid TOML|cannot open the scenario file|has no \[mpc\] section|"
                        r"has an \[mpc\] section|too large|too big|too long|too deep|nest|depth|"
                        r"size|limit|refused before parsing|bytes; at most|dotted parts|non-ASCII|"
                        r"is a directory|is a FIFO|is a device|not a regular file", re.IGNORECASE)
KEY = re.compile(r"^([A-Za-z0-9_-]+(?:\.[A-Za-z0-9_-]+)*): (.*)$", re.DOTALL)


def check_message(case, path, first_line, text_lines):
    """Why an exit-2 message is malformed (None when it is fine)."""
    m = re.match(r"^marangoni (?:simulate|mpc): (.*)$", first_line)
    if not m:
        return "does not start with 'marangoni <command>: '"
    rest = m.group(1)
    if not rest.startswith(path):
        return "does not name the scenario file"
    rest = rest[len(path):]
    line = re.match(r"^:(\d+)", rest)
    if line:
        if text_lines is not None and int(line.group(1)) > text_lines + 1:
            return f"line {line.group(1)} is past the end of the file"
        rest = rest[line.end():]
    if not rest.startswith(": "):
        return "no ': ' after the file and line"
    rest = rest[2:]
    km = KEY.match(rest)
    if km and " " not in km.group(1):
        key = km.group(1)
        if key in case.keys or key in case.missing:
            return None
        if case.key_pattern and re.fullmatch(case.key_pattern, key):
            return None
        parent = key.rsplit(".", 1)[0] if "." in key else ""
        if case.missing and (parent == "" or parent in case.keys):
            return None  # a required key that the input lacks (or its alternative)
        return f"names key '{key}', which is not in the input"
    if DOCUMENTED.search(rest):
        return None
    return "neither a key path nor a documented message"


def check_archive(path):
    """Why an archive of an exit-0 run is not acceptable (None when it is)."""
    import h5py
    import numpy as np
    problems = []
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fiu":
                data = obj[()]
                if not np.all(np.isfinite(data)):
                    problems.append(f"/{name} is not finite")
        f.visititems(visit)
        if "summary" not in f:
            problems.append("no /summary")
        else:
            attrs = f["summary"].attrs
            for k in attrs:
                v = np.asarray(attrs[k])
                if v.dtype.kind in "fiu" and not np.all(np.isfinite(v)):
                    problems.append(f"/summary {k} is not finite")
            if not attrs.get("steps", 0) > 0:
                problems.append("/summary steps is not > 0")
    return "; ".join(problems[:3]) or None


class Result:
    def __init__(self, case):
        self.case = case
        self.exit = None
        self.first_line = ""
        self.failures = []
        self.seconds = 0.0
        self.max_rss = 0  # bytes

    @property
    def outcome(self):
        if self.failures:
            return self.failures[0][0]
        return {0: "ok: ran (exit 0)", 1: "ok: runtime failure (exit 1)",
                2: "ok: rejected (exit 2)"}[self.exit]


def run_limited(argv, cwd, stderr, env, timeout):
    """(exit code or "timeout", peak RSS in bytes) of argv under limit_child."""
    proc = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=stderr, env=env, preexec_fn=limit_child)
    expired = threading.Event()

    def kill():
        expired.set()
        proc.send_signal(signal.SIGKILL)

    timer = threading.Timer(timeout, kill)
    timer.start()
    _, status, usage = os.wait4(proc.pid, 0)
    timer.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    return ("timeout" if expired.is_set() else proc.returncode), usage.ru_maxrss * 1024


def run_case(case, binary, timeout, keep):
    result = Result(case)
    d = tempfile.mkdtemp(prefix="hostile-", dir=keep)
    try:
        scenario = os.path.join(d, "case.toml")
        if case.writer:
            case.writer(scenario)
            text_lines = None
        else:
            with open(scenario, "w", encoding="utf-8", newline="") as f:
                f.write(case.text)
            text_lines = case.text.count("\n")
        inputs = {"case.toml"}
        for name, content in case.files.items():
            inputs.add(name)
            if callable(content):
                content(d)
            else:
                with open(os.path.join(d, name), "wb") as f:
                    f.write(content)
        out = os.path.join(d, "out.h5")
        env = dict(os.environ, OMP_NUM_THREADS="1")
        start = time.monotonic()
        with open(os.path.join(d, "stderr"), "w+b") as err:
            inputs.add("stderr")
            result.exit, result.max_rss = run_limited(
                [binary, case.command, scenario, "-o", out, "-q"], d, err, env, timeout)
            result.seconds = time.monotonic() - start
            size = err.tell()
            err.seek(0)
            head = err.read(4096).decode("utf-8", "replace")
        result.first_line = head.splitlines()[0] if head.strip() else ""
        fail = result.failures.append
        if result.exit == "timeout":
            fail(("HANG (timeout)", f"> {timeout:g} s"))
            return result
        if result.exit < 0:
            fail(("CRASH (signal)", f"signal {-result.exit}"))
            return result
        if result.exit not in (0, 1, 2):
            fail(("bad exit code", str(result.exit)))
            return result
        if size > STDERR_LIMIT:
            fail(("stderr flood", f"{size} bytes of stderr"))
        left = sorted(n for n in os.listdir(d) if n not in inputs)
        if result.exit != 0 and left:
            fail(("leftover file after a failure", ", ".join(left)))
        if result.exit != 0 and result.max_rss > FAILED_RUN_RSS:
            fail(("failed only after using memory",
                  f"peak RSS {result.max_rss >> 20} MB > {FAILED_RUN_RSS >> 20} MB"))
        if result.exit == 2:
            why = check_message(case, scenario, result.first_line, text_lines)
            if why:
                fail(("malformed exit-2 message", why))
        if result.exit == 0:
            if not case.may_accept:
                fail(("ACCEPTED invalid input (exit 0)", ""))
            if not os.path.exists(out):
                fail(("exit 0 without an archive", ""))
            else:
                why = check_archive(out)
                if why:
                    fail(("exit 0 with a bad archive", why))
        if case.must_exit_2 and result.exit == 1:
            fail(("exit 1 where bad input (exit 2) is due", ""))
        return result
    finally:
        if keep is None:
            shutil.rmtree(d, ignore_errors=True)


# ---- Main ------------------------------------------------------------------------

def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("marangoni", nargs="?", default=os.path.join(ROOT, "build/app/marangoni"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=10.0, help="s of wall time per case")
    parser.add_argument("--filter", default="", help="run only the cases whose id matches this regex")
    parser.add_argument("--failures-only", action="store_true", help="print only the failing cases")
    parser.add_argument("--all", action="store_true", help="print every case's outcome")
    parser.add_argument("--list", action="store_true", help="list the cases, run nothing")
    parser.add_argument("--keep", metavar="DIR", help="keep each case's folder under DIR")
    parser.add_argument("--budget", type=float, default=420.0,
                        help="s of wall time in all; cases not started by then fail as not run")
    args = parser.parse_args()

    cases = [c for c in all_cases() if re.search(args.filter, c.id)]
    if args.list:
        for c in cases:
            print(c.id)
        print(f"{len(cases)} cases", file=sys.stderr)
        return 0
    binary = os.path.abspath(args.marangoni)
    if not os.access(binary, os.X_OK):
        print(f"hostile_corpus: {binary} is not an executable", file=sys.stderr)
        return 2
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)

    start = time.monotonic()

    def run(case):
        if time.monotonic() - start > args.budget:
            result = Result(case)
            result.failures.append(("NOT RUN (time budget)", f"{args.budget:g} s spent"))
            return result
        return run_case(case, binary, args.timeout, args.keep)

    # The slow ones first, so that they do not finish last on one worker.
    order = sorted(cases, key=lambda c: c.family not in ("reported", "oversized", "csv", "nesting"))
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, order))
    elapsed = time.monotonic() - start
    failed = [r for r in results if r.failures]

    if not args.failures_only:
        counts = {}
        for r in results:
            counts.setdefault(r.outcome, {}).setdefault(r.case.family, 0)
            counts[r.outcome][r.case.family] += 1
        families = list(dict.fromkeys(c.family for c in cases))
        print(f"hostile corpus: {len(results)} cases against {binary}, {elapsed:.0f} s "
              f"with {args.jobs} workers")
        width = max(len(o) for o in counts)
        print(f"{'outcome':<{width}}  {'total':>5}  " + "  ".join(f"{f:>10}" for f in families))
        for outcome in sorted(counts, key=lambda o: (o.startswith("ok"), o)):
            row = counts[outcome]
            print(f"{outcome:<{width}}  {sum(row.values()):>5}  " +
                  "  ".join(f"{row.get(f, 0):>10}" for f in families))
        print()
        if args.all:
            for r in results:
                print(f"{r.outcome:<32} {r.case.id}  exit {r.exit}  {r.seconds:.1f} s  "
                      f"{r.max_rss >> 20} MB  {r.first_line[:160]}")
            print()
    if failed:
        if not args.failures_only:
            print(f"{len(failed)} failing cases (mutation -> exit code -> first stderr line):")
        for r in sorted(failed, key=lambda r: (r.failures[0][0], r.case.id)):
            why = "; ".join(f"{k}{': ' + v if v else ''}" for k, v in r.failures)
            print(f"FAIL {r.case.id} -> exit {r.exit} -> {r.first_line[:200]!r}  [{why}]")
    elif not args.failures_only:
        print("every case behaved")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
