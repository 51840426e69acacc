"""Write a table set as C99 data files for the embeddable runtime (``runtime/uqh_empc.h``).

Per controller a data-only ``uqh_empc_<loop>_<j>.c`` (static const arrays and one
``uqh_empc_controller`` descriptor: the region search tree, its lists, the critical regions'
half-spaces and laws of table-format schema 3) and its ``.h`` (the descriptor's declaration and
macros); for the set ``uqh_empc_tables.h`` / ``.c`` (every descriptor by mode, the switching data, the
set's sha256) and ``uqh_empc_golden.h`` (golden vectors: sampled parameters with the numpy
evaluator's first move and law index, and mode-selection cases, replayed by
``runtime/example/main.c``).

Every number is a C99 hexadecimal floating literal, so the C compiler reads back exactly the
double of the table (double storage) or the table's value rounded once to float32 (float
storage). Numpy-only; see ``docs/embedding-c.md``.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uqh_empc.loops import ALTITUDE, ATTITUDE
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.native import descriptor_dims
from uqh_empc.runtime.tables import ControllerTable, TableSet, embedded_bytes
from uqh_empc.runtime.tick_data import switching_data, tick_data
from uqh_empc.switching import altitude_mode, attitude_mode

__all__ = ["PRECISIONS", "LAYOUTS", "ExportError", "ExportReport", "ControllerExport", "c_float", "export_c", "c_name",
           "resolved_bytes",
           "DESCRIPTOR_ARRAYS", "worst_case_tests", "law_scale"]  # fmt: skip

PRECISIONS = ("double", "float")

MAX_THETA = 16
"""Default ``UQH_EMPC_MAX_THETA`` of ``uqh_empc.h``."""
MAX_OUTPUTS = 4
"""Default ``UQH_EMPC_MAX_OUTPUTS``."""
MAX_RATE_CELLS = 8
"""Default ``UQH_EMPC_MAX_RATE_CELLS``."""
MAX_ELEMENTS = 16
"""Default ``UQH_EMPC_MAX_ELEMENTS``."""

GOLDEN_PER_CONTROLLER = 48
"""In-box golden vectors per controller (plus one outside the box)."""
GOLDEN_MARGIN = 1e-4
"""Smallest margin (normalised units) of a golden vector's decisions (the splits on its tree path
and the region checks of its list), so that its law is the same in float compute and storage."""
GOLDEN_SEED = 20240611

DESCRIPTOR_ARRAYS = (
    ("center", "float"), ("inv_scale", "float"), ("theta_lo", "float"), ("theta_hi", "float"), ("laws", "float"),
    ("tree_hp", "float"), ("tree_axis", "int32"), ("node_hp", "int32"), ("node_next", "int32"), ("list_offsets", "int32"),
    ("list_regions", "int32"), ("list_masks", "uint32"), ("list_row_offsets", "int32"), ("list_rows", "int32"),
    ("hyperplanes", "float"), ("region_offsets", "int32"), ("region_rows", "int32"), ("region_law", "int32"),
)  # fmt: skip
"""The arrays of ``uqh_empc_controller`` in its field order, and their C type: "float" arrays are
written in the storage precision, "int32" as int32_t, "uint32" (the list masks) as uint32_t.
``tree_axis`` (the axis splits, :meth:`ControllerTable.tree_axes`), ``list_row_offsets`` and
``list_rows`` (the resolved list rows, :meth:`ControllerTable.entry_row_refs`) are derived, not
table arrays; the resolved rows are NULL in the compact layout."""

LAYOUTS = ("fast", "compact")
"""``fast``: the descriptors carry every list entry's tested rows resolved (``list_rows``, 4 bytes
per tested row of every entry), which saves the walk through the region's rows and mask at each
entry; ``compact``: without them (the list masks select the rows)."""

RESOLVED_ARRAYS = ("list_row_offsets", "list_rows")
DERIVED_ARRAYS = ("tree_axis", *RESOLVED_ARRAYS)
"""The descriptor's arrays that ``export_c`` derives from the table arrays (every layout has ``tree_axis``)."""

_INT32_MAX = 2**31 - 1
_INT64_MAX = 2**63 - 1
_OWN_FILE = re.compile(r"^uqh_empc_((attitude|altitude)_\d+|tick_data)\.[ch]$")


class ExportError(ValueError):
    """A table set that cannot be exported (the message names the controller and the limit)."""


@dataclass(frozen=True)
class ControllerExport:
    """What was exported for one controller."""

    loop: str
    mode: int
    symbol: str
    n_theta: int
    n_u: int
    n_nodes: int
    n_regions: int
    worst_case_tests: int
    bytes_double: int
    bytes_float: int


@dataclass(frozen=True)
class ExportReport:
    """The result of :func:`export_c`."""

    out: Path
    precision: str
    layout: str
    sha256: str
    files: tuple[Path, ...]
    controllers: tuple[ControllerExport, ...] = field(default_factory=tuple)

    @property
    def bytes_double(self) -> int:
        return sum(c.bytes_double for c in self.controllers)

    @property
    def bytes_float(self) -> int:
        return sum(c.bytes_float for c in self.controllers)


def c_name(loop: str, mode: int) -> str:
    """C identifier of a controller's descriptor: ``uqh_empc_attitude_3``."""
    return f"uqh_empc_{loop}_{int(mode)}"


def c_float(value: float, precision: str = "double") -> str:
    """Exact C99 hexadecimal literal of ``value`` (rounded once to float32 for ``"float"``).

    Raises
    ------
    ExportError
        If the value is not finite (or overflows float32).
    """
    x = float(value)
    if precision == "float":
        with np.errstate(over="ignore"):
            x = float(np.float32(x))
    if not math.isfinite(x):
        raise ExportError(f"the value {value!r} is not finite in {precision}")
    text = x.hex()  # e.g. '-0x1.999999999999ap-4', exact
    if precision == "float":
        mantissa, exponent = text.split("p")
        if "." in mantissa:
            mantissa = mantissa.rstrip("0").rstrip(".")
        text = f"{mantissa}p{exponent}f"
    return text


def _real(value: float) -> str:
    """A ``uqh_empc_real`` constant: the exact double literal, cast to the compute precision."""
    return f"(uqh_empc_real){c_float(value, 'double')}"


def _check_literal(text: str, value: float, precision: str) -> None:
    expected = float(np.float32(value)) if precision == "float" else float(value)
    if float.fromhex(text.rstrip("f")) != expected:  # pragma: no cover - guards c_float
        raise ExportError(f"literal {text} does not read back as {expected!r}")


def _floats(values: np.ndarray, precision: str, per_line: int) -> str:
    flat = np.asarray(values, dtype=np.float64).ravel()
    if flat.size == 0:
        return "    0"
    items = [c_float(v, precision) for v in flat]
    for text, v in zip(items, flat):
        _check_literal(text, v, precision)
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "    " + ",\n    ".join(lines)


def _ints(values: np.ndarray, per_line: int = 16, suffix: str = "") -> str:
    flat = np.asarray(values).ravel()
    if flat.size == 0:
        return f"    0{suffix}"
    items = [f"{int(v)}{suffix}" for v in flat.tolist()]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "    " + ",\n    ".join(lines)


def _int32(table: ControllerTable, name: str, values: np.ndarray | None = None) -> np.ndarray:
    a = table.arrays[name] if values is None else values
    if a.size and (a.min() < -_INT32_MAX - 1 or a.max() > _INT32_MAX):
        raise ExportError(f"{table.loop}-{table.mode}: {name} does not fit int32")
    return a.astype(np.int64)


def worst_case_tests(table: ControllerTable) -> int:
    """Largest number of half-plane tests of one evaluation, computed from the arrays.

    Over the leaves: the leaf's depth plus, for a list leaf, the tested rows of every entry of
    its list (the manifest's ``counts["worst_case_tests"]``; a pass 2, in a numerical gap between
    regions, tests the list's rows once more).

    Parameters
    ----------
    table : ControllerTable

    Returns
    -------
    int
    """
    a = table.arrays
    hp, nxt = a["node_hp"].astype(np.int64), a["node_next"].astype(np.int64)
    depth = np.zeros(hp.size, dtype=np.int64)
    for k in np.flatnonzero(hp >= 0):  # children follow their parents: one forward pass
        depth[nxt[k]] = depth[nxt[k] + 1] = depth[k] + 1
    rows = table.entry_rows()
    list_rows = np.add.reduceat(rows, a["list_offsets"][:-1]) if rows.size else np.zeros(0, dtype=np.int64)
    is_list = hp == fmt.LIST_LEAF
    depth[is_list] += list_rows[nxt[is_list]]
    return int(depth[hp < 0].max())


def law_scale(table: ControllerTable) -> np.ndarray:
    """Per output: the largest L1 norm of its laws' rows (a bound of ``|du0_j|`` over the box).

    Parameters
    ----------
    table : ControllerTable

    Returns
    -------
    (n_u,) ndarray
    """
    if hasattr(table, "representative"):  # the representative's, output by output through the image map
        return law_scale(table.representative)[table.u_perm[0]]
    a = table.arrays
    off = a["law_offsets"]
    scale = np.array([np.abs(a["laws"][off[j] : off[j + 1]]).sum(axis=1).max() for j in range(table.n_u)])
    d = table.domain  # a stored domain's elements permute the outputs
    return np.max(scale[d.u_perm], axis=0)


def _storage_guard(symbol: str, precision: str) -> str:
    if precision == "float":
        return (
            "#if !UQH_EMPC_STORAGE_IS_FLOAT\n"
            f'#error "{symbol} was exported with --precision float: compile with -DUQH_EMPC_STORAGE_FLOAT"\n'
            "#endif\n"
        )
    return (
        "#if UQH_EMPC_STORAGE_IS_FLOAT\n"
        f'#error "{symbol} was exported with --precision double: compile without -DUQH_EMPC_STORAGE_FLOAT"\n'
        "#endif\n"
    )


def _banner(what: str, table_set: TableSet, precision: str, layout: str) -> str:
    return (
        f"/* {what}\n"
        f" * Generated by `uqh-empc export-c --precision {precision} --layout {layout}` from the table set\n"
        f" * sha256 {table_set.sha256} (package {table_set.manifest.get('package_version', '?')}).\n"
        " * Data only: do not edit; regenerate from the tables. */\n"
    )


def resolved_bytes(table: ControllerTable) -> int:
    """Bytes of the resolved list rows of the fast layout (``list_row_offsets`` and ``list_rows``, int32)."""
    return 4 * (int(table.arrays["list_regions"].size) + 1 + int(table.entry_rows().sum()))


_ARRAY_TYPES = {"float": "uqh_empc_store", "double": "double", "int32": "int32_t", "uint32": "uint32_t", "uint16": "uint16_t",
                "uint8": "uint8_t", "uint64": "uint64_t"}  # fmt: skip
_ACTIVE_SET_ARRAYS = (
    ("center", "float"), ("inv_scale", "float"), ("theta_lo", "float"), ("theta_hi", "float"), ("tree_hp", "float"),
    ("tree_axis", "int32"), ("node_hp", "int32"), ("node_next", "int32"), ("list_offsets", "int32"),
    ("region_sets", "int32"), ("set_offsets", "int32"), ("set_rows", "uint8"), ("list_regions16", "uint16"),
    ("list_row_masks", "uint64"), ("kkt_r", "double"), ("kkt_m", "double"), ("kkt_k", "double"), ("kkt_z", "double"),
    ("kkt_scale", "double"),
)  # fmt: skip
"""The arrays of an active-set descriptor and their C types (the KKT data in double in every build:
the representation computes in double, ``runtime/uqh_empc.h``)."""


def _c_array(sym: str, name: str, kind: str, values: np.ndarray, precision: str, width: int) -> str:
    if kind in ("float", "double"):
        text = _floats(values, precision if kind == "float" else "double", width if values.ndim == 2 else 4)
    elif kind in ("uint32", "uint64"):
        text = _ints(values, suffix="u" if kind == "uint32" else "ull", per_line=8)
    else:
        text = _ints(values)
    return f"static const {_ARRAY_TYPES[kind]} {sym}_{name}[{max(values.size, 1)}] = {{\n{text}\n}};\n\n"


def _element_init(perm, sign, u_perm, u_sign) -> str:
    def row(values, size):
        values = [int(v) for v in values] + [0] * (size - len(values))
        return "{" + ", ".join(map(str, values)) + "}"

    return f"{{{row(perm, MAX_THETA)}, {row(sign, MAX_THETA)}, {row(u_perm, MAX_OUTPUTS)}, {row(u_sign, MAX_OUTPUTS)}}}"


def _descriptor(sym: str, values: dict[str, str]) -> str:
    """The positional initializer of ``uqh_empc_controller`` (every field in the struct's order: the
    ctypes mirror :class:`uqh_empc.runtime.native._Controller` of the header, checked by a test)."""
    from uqh_empc.runtime.native import _Controller

    lines = []
    for name, ctype in _Controller._fields_:
        if name in values:
            value = values[name]
        elif name in ("law_offsets", "keys"):
            value = "{0}"
        elif name == "image":
            value = _element_init([], [], [], [])
        elif ctype.__name__ == "c_void_p":
            value = "NULL"
        elif ctype.__name__ == "c_double":
            value = "(uqh_empc_real)0"
        else:
            value = "0"
        lines.append(f"    {value}, /* {name} */")
    lines[-1] = lines[-1].replace(", /*", " /*", 1)
    return f"const uqh_empc_controller {sym} = {{\n" + "\n".join(lines) + "\n};\n"


def _header(table_set: TableSet, table, precision: str, layout: str, macros: dict[str, int], extra: str = "") -> str:
    loop, mode = table.loop, table.mode
    sym = c_name(loop, mode)
    macro = sym.upper()
    n, u = table.n_theta, table.n_u
    header = _banner(f"{sym}.h - the {loop} controller of mode {mode}.", table_set, precision, layout)
    header += f"#ifndef {macro}_H\n#define {macro}_H\n\n#include \"uqh_empc.h\"\n\n"
    header += _storage_guard(sym, precision)
    header += (
        f"#if UQH_EMPC_SCHEMA != {fmt.SCHEMA}\n#error \"{sym} is table-format schema {fmt.SCHEMA}: use the runtime of that schema\"\n#endif\n"
        f"#if UQH_EMPC_MAX_THETA < {n}\n#error \"{sym} needs UQH_EMPC_MAX_THETA >= {n}\"\n#endif\n"
        f"#if UQH_EMPC_MAX_OUTPUTS < {u}\n#error \"{sym} needs UQH_EMPC_MAX_OUTPUTS >= {u}\"\n#endif\n\n"
        "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        f"#define {macro}_N_THETA {n}\n"
        f"#define {macro}_N_U {u}\n"
        + extra
        + "".join(f"#define {macro}_{k} {v}\n" for k, v in macros.items())
        + f"\nextern const uqh_empc_controller {sym};\n\n"
        "#ifdef __cplusplus\n}\n#endif\n\n"
        f"#endif /* {macro}_H */\n"
    )
    return header


def _domain_fields(sym: str, table, body: list[str]) -> dict[str, str]:
    """The symmetry fields of a stored descriptor (its fundamental domain's elements and keys)."""
    d = table.domain
    if d.order <= 1:
        return {"n_elements": "1"}
    if d.order > MAX_ELEMENTS:
        raise ExportError(f"{table.loop}-{table.mode}: a stabiliser of {d.order} elements exceeds {MAX_ELEMENTS}")
    items = ",\n    ".join(_element_init(d.theta_perm[e], d.theta_sign[e], d.u_perm[e], d.u_sign[e]) for e in range(d.order))
    body.append(f"static const uqh_empc_element {sym}_elements[{d.order}] = {{\n    {items}\n}};\n\n")
    keys = list(d.keys) + [0] * (MAX_THETA - len(d.keys))
    return {"n_elements": str(d.order), "n_keys": str(len(d.keys)), "keys": "{" + ", ".join(map(str, keys)) + "}",
            "elements": f"{sym}_elements"}  # fmt: skip


def _controller_files(table_set: TableSet, table, precision: str, layout: str) -> tuple[str, str, ControllerExport]:
    if hasattr(table, "representative"):
        return _mapped_files(table_set, table, precision, layout)
    if table.representation == "active-set":
        return _active_set_files(table_set, table, precision, layout)
    return _laws_files(table_set, table, precision, layout)


def _mapped_files(table_set: TableSet, table, precision: str, layout: str) -> tuple[str, str, ControllerExport]:
    """A mapped controller: its box and normalisation, its representative and its image map."""
    loop, mode = table.loop, table.mode
    sym = c_name(loop, mode)
    rep = c_name(table.representative.loop, table.representative.mode)
    n, u = table.n_theta, table.n_u
    bytes_d, bytes_f = 4 * n * 8 + 40, 4 * n * 4 + 40
    macros = {"BYTES_DOUBLE": bytes_d, "BYTES_FLOAT": bytes_f}
    extra = f"/* the image of {rep}: its tables serve this controller (theta and du0 mapped exactly) */\n"
    header = _header(table_set, table, precision, layout, macros, extra)
    body = [_banner(f"{sym}.c - the {loop} controller of mode {mode}.", table_set, precision, layout),
            f'#include "{sym}.h"\n#include "{rep}.h"\n\n']  # fmt: skip
    for name in ("center", "inv_scale", "theta_lo", "theta_hi"):
        body.append(_c_array(sym, name, "float", table.arrays[name], precision, 4))
    values = {
        "n_theta": str(n), "n_u": str(u), "len_center": str(n), "box_tol": _real(table.box_tolerance),
        **{name: f"{sym}_{name}" for name in ("center", "inv_scale", "theta_lo", "theta_hi")},
        "representation": str(fmt.REPRESENTATIONS.index(table.representation)), "representative": f"&{rep}",
        "image": _element_init(table.theta_perm[0], table.theta_sign[0], table.u_perm[0], table.u_sign[0]),
    }  # fmt: skip
    body.append(_descriptor(sym, values))
    worst = worst_case_tests(table.representative) if table.representation == "laws" else 0
    return header, "".join(body), ControllerExport(loop, mode, sym, n, u, 0, 0, worst, bytes_d, bytes_f)


def _active_set_files(table_set: TableSet, table, precision: str, layout: str) -> tuple[str, str, ControllerExport]:
    """A stored active-set controller: the tree, its lists of regions, the regions' sets, the KKT data."""
    a = dict(table.arrays)
    a["tree_axis"] = table.tree_axes()
    a["list_regions16"] = a["list_regions"]
    loop, mode = table.loop, table.mode
    sym = c_name(loop, mode)
    n, u = table.n_theta, table.n_u
    n_regions = a["region_sets"].shape[0] - 1
    if n_regions > 65535:
        raise ExportError(f"{loop}-{mode}: {n_regions} regions exceed the 16-bit list entries of an active-set table")
    body = [_banner(f"{sym}.c - the {loop} controller of mode {mode} (active-set).", table_set, precision, layout),
            f'#include "{sym}.h"\n\n']  # fmt: skip
    total = {"double": 0, "float": 0}
    for name, kind in _ACTIVE_SET_ARRAYS:
        body.append(_c_array(sym, name, kind, a[name], precision, n + 1 if name in ("tree_hp", "kkt_r", "kkt_z") else 8))
        for p, size in (("double", 8), ("float", 4)):
            width = {"float": size, "double": 8, "int32": 4, "uint8": 1, "uint16": 2, "uint64": 8}[kind]
            total[p] += a[name].size * width
    tol = float(a["kkt_tolerance"][0])
    values = {
        "n_theta": str(n), "n_u": str(u), "n_tree_hp": str(a["tree_hp"].shape[0]), "n_nodes": str(a["node_hp"].shape[0]),
        "tree_depth": str(int(a["tree_depth"][0])), "n_lists": str(a["list_offsets"].shape[0] - 1),
        "n_regions": str(n_regions), "len_center": str(n), "len_tree_hp": str(a["tree_hp"].size),
        "len_nodes": str(a["node_hp"].shape[0]), "len_list_offsets": str(a["list_offsets"].shape[0]),
        "len_list_regions": str(a["list_regions"].shape[0]), "len_region_offsets": str(n_regions + 1),
        "len_tree_axis": str(a["tree_hp"].shape[0]), "box_tol": _real(table.box_tolerance),
        "representation": "UQH_EMPC_REP_ACTIVE_SET", "n_rows": str(a["kkt_r"].shape[0]),
        "n_sets": str(a["set_offsets"].shape[0] - 1), "len_set_rows": str(a["set_rows"].shape[0]),
        "kkt_tol": f"{c_float(tol)} /* {tol!r} */",
        **{name: f"{sym}_{name}" for name, _ in _ACTIVE_SET_ARRAYS},
    }  # fmt: skip
    values.update(_domain_fields(sym, table, body))
    bytes_d, bytes_f = total["double"], total["float"]
    flops = int(table_set.manifest_entry(loop, mode)["worst_case_flops"]["active-set"])
    macros = {"N_NODES": a["node_hp"].shape[0], "N_REGIONS": n_regions, "N_SETS": a["set_offsets"].shape[0] - 1,
              "WORST_CASE_FLOPS": flops, "BYTES_DOUBLE": bytes_d, "BYTES_FLOAT": bytes_f}  # fmt: skip
    extra = "/* the static worst case of one first move in floating-point operations (mpt.table_contract) */\n"
    header = _header(table_set, table, precision, layout, macros, extra)
    body.append(_descriptor(sym, values))
    info = ControllerExport(loop, mode, sym, n, u, a["node_hp"].shape[0], n_regions, 0, bytes_d, bytes_f)
    return header, "".join(body), info


def _laws_files(table_set: TableSet, table: ControllerTable, precision: str,
                layout: str) -> tuple[str, str, ControllerExport]:  # fmt: skip
    a = dict(table.arrays)
    a["tree_axis"] = table.tree_axes()
    # only the region rows some list entry tests, the masks over them (the same tests: table_contract)
    a["region_offsets"], a["region_rows"], a["list_masks"] = table.embedded_rows()
    resolved = layout == "fast"
    if resolved:
        a["list_row_offsets"], a["list_rows"] = table.entry_row_refs()
    loop, mode = table.loop, table.mode
    sym = c_name(loop, mode)
    n, u = table.n_theta, table.n_u
    w = n + 1
    for name in ("laws", "tree_hp", "hyperplanes", "list_regions", "region_rows", "region_law", *RESOLVED_ARRAYS):
        if name in a and a[name].size > _INT32_MAX:
            raise ExportError(f"{loop}-{mode}: {name} has too many entries for int32 indices")
    # the runtime's law index is int64_t (uqh_empc_evaluate); its descriptor check refuses a larger product
    counts = np.diff(a["law_offsets"])
    if int(np.prod(counts.astype(object))) * table.domain.order > _INT64_MAX:
        raise ExportError(f"{loop}-{mode}: the law index (product of the law counts) does not fit int64")
    dims = descriptor_dims(table, a["list_rows"].size if resolved else 0)
    dims["len_region_rows"] = int(a["region_rows"].size)
    worst = worst_case_tests(table)
    # the evaluator's arrays (embedded_bytes), the box theta_lo, theta_hi (for uqh_empc_clip), the
    # axis marks and in the fast layout the resolved list rows
    extra = 4 * (a["tree_axis"].size + (a["list_row_offsets"].size + a["list_rows"].size if resolved else 0))
    bytes_d = embedded_bytes(table, "double") + 2 * n * 8 + extra
    bytes_f = embedded_bytes(table, "float") + 2 * n * 4 + extra
    flops = int(table_set.manifest_entry(loop, mode)["worst_case_flops"]["laws"])
    comment = ("/* worst-case number of half-plane tests of one evaluation (the largest leaf depth plus,\n"
               " * for a list leaf, the rows its list tests (list masks); a pass 2, in a numerical gap between\n"
               " * regions, tests the list's rows once more: uqh_empc_worst_case_tests), and the static worst\n"
               " * case in floating-point operations (mpt.table_contract, both passes) */\n")  # fmt: skip
    macros = {"N_NODES": dims["n_nodes"], "N_REGIONS": dims["n_regions"], "WORST_CASE_TESTS": worst,
              "WORST_CASE_FLOPS": flops, "BYTES_DOUBLE": bytes_d, "BYTES_FLOAT": bytes_f}  # fmt: skip
    header = _header(table_set, table, precision, layout, macros, comment)
    body = [_banner(f"{sym}.c - the {loop} controller of mode {mode}.", table_set, precision, layout), f'#include "{sym}.h"\n\n']
    for name, kind in DESCRIPTOR_ARRAYS:
        if name not in a:
            continue  # the resolved rows in the compact layout: NULL
        values = a[name] if kind != "int32" or name in DERIVED_ARRAYS else _int32(table, name, a[name])
        body.append(_c_array(sym, name, kind, values, precision, w))
    law_offsets = ", ".join(str(int(v)) for v in _int32(table, "law_offsets"))
    values = {k: str(int(v)) for k, v in dims.items()}
    values.update({
        "box_tol": f"{_real(table.box_tolerance)} /* {table.box_tolerance!r} */",
        "list_tol": f"{_real(table.list_tolerance)} /* {table.list_tolerance!r} */",
        **{name: (f"{sym}_{name}" if name in a else "NULL") for name, _ in DESCRIPTOR_ARRAYS},
        "law_offsets": f"{{{law_offsets}}}", "representation": "UQH_EMPC_REP_LAWS",
    })  # fmt: skip
    values.update(_domain_fields(sym, table, body))
    body.append(_descriptor(sym, values))
    info = ControllerExport(loop, mode, sym, n, u, dims["n_nodes"], dims["n_regions"], worst, bytes_d, bytes_f)
    return header, "".join(body), info


def _switching(table_set: TableSet) -> tuple[str, dict]:
    cfg = table_set.config
    sw = switching_data(cfg)
    # only the entries in use: the arrays of uqh_empc_switching are sized by UQH_EMPC_MAX_RATE_CELLS,
    # which may be set to anything >= n (the rest is zero)
    edges = list(sw.edges) or [0.0]
    text = (
        "const uqh_empc_switching uqh_empc_switching_data = {\n"
        f"    {sw.n_cells}, /* n_cells */\n"
        f"    {{{', '.join(_real(e) for e in edges)}}}, /* edges {list(sw.edges)} */\n"
        f"    {{{', '.join(map(str, sw.mode_of_cells))}}}, /* mode_of_cells */\n"
        f"    {{{', '.join(map(str, sw.cells_of_mode))}}}, /* cells_of_mode */\n"
        f"    {_real(sw.attitude_hysteresis)}, /* attitude_hysteresis {sw.attitude_hysteresis!r} */\n"
        f"    {_real(sw.tilt_limit)}, /* tilt_limit {sw.tilt_limit!r} */\n"
        f"    {_real(sw.altitude_hysteresis)} /* altitude_hysteresis {sw.altitude_hysteresis!r} */\n"
        "};\n"
    )
    return text, {"n_cells": sw.n_cells, "n_modes": cfg.attitude.grid.n_modes}


def _set_files(table_set: TableSet, infos: list[ControllerExport], precision: str, layout: str) -> tuple[str, str]:
    cfg = table_set.config
    n_att, n_alt = cfg.attitude.n_modes, cfg.altitude.n_modes
    present = {(i.loop, i.mode) for i in infos}
    header = _banner("uqh_empc_tables.h - every controller of the table set and the switching data.", table_set,
                     precision, layout)  # fmt: skip
    header += "#ifndef UQH_EMPC_TABLES_H\n#define UQH_EMPC_TABLES_H\n\n#include \"uqh_empc.h\"\n"
    for i in infos:
        header += f'#include "{i.symbol}.h"\n'
    header += "\n" + _storage_guard("this table set", precision)
    header += (
        f"#if UQH_EMPC_MAX_RATE_CELLS < {cfg.attitude.grid.n_cells}\n"
        f"#error \"the switching data needs UQH_EMPC_MAX_RATE_CELLS >= {cfg.attitude.grid.n_cells}\"\n#endif\n\n"
        "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        "/* identity of the table set: the manifest checksum (TableSet.sha256) */\n"
        f'#define UQH_EMPC_TABLES_SHA256 "{table_set.sha256}"\n'
        f'#define UQH_EMPC_TABLES_PRECISION "{precision}"\n'
        f"#define UQH_EMPC_TABLES_STORAGE_FLOAT {1 if precision == 'float' else 0}\n"
        f"/* fast: the lists' tested rows resolved (list_rows); compact: without them */\n"
        f'#define UQH_EMPC_TABLES_LAYOUT "{layout}"\n'
        f"/* laws: half-spaces and affine laws; active-set: optimal active sets certified by a KKT solve */\n"
        f'#define UQH_EMPC_TABLES_REPRESENTATION "{table_set.representation}"\n'
        f"#define UQH_EMPC_N_ATTITUDE_MODES {n_att}\n"
        f"#define UQH_EMPC_N_ALTITUDE_MODES {n_alt}\n"
        f"#define UQH_EMPC_TABLES_BYTES_DOUBLE {sum(i.bytes_double for i in infos)}\n"
        f"#define UQH_EMPC_TABLES_BYTES_FLOAT {sum(i.bytes_float for i in infos)}\n"
        f"/* the largest worst-case number of half-plane tests of one controller */\n"
        f"#define UQH_EMPC_TABLES_WORST_CASE_TESTS {max((i.worst_case_tests for i in infos), default=0)}\n\n"
        "/* controller of attitude mode j is uqh_empc_attitude[j - 1] (NULL if the set lacks it;\n"
        " * uqh_empc_evaluate(NULL, ...) returns -UQH_EMPC_STATUS_BAD_TABLE) */\n"
        f"extern const uqh_empc_controller *const uqh_empc_attitude[{n_att}];\n"
        f"extern const uqh_empc_controller *const uqh_empc_altitude[{n_alt}];\n"
        "/* the mode selection of the configuration the tables were built from */\n"
        "extern const uqh_empc_switching uqh_empc_switching_data;\n\n"
        "#ifdef __cplusplus\n}\n#endif\n\n#endif /* UQH_EMPC_TABLES_H */\n"
    )

    def table_of(loop: str, count: int) -> str:
        items = [f"&{c_name(loop, j)}" if (loop, j) in present else "NULL" for j in range(1, count + 1)]
        return f"const uqh_empc_controller *const uqh_empc_{loop}[{count}] = {{{', '.join(items)}}};\n"

    switching, _ = _switching(table_set)
    body = _banner("uqh_empc_tables.c - controller tables by mode and the switching data.", table_set, precision,
                   layout)  # fmt: skip
    body += '#include "uqh_empc_tables.h"\n\n'
    body += table_of("attitude", n_att) + table_of("altitude", n_alt) + "\n" + switching
    return header, body


def _tick_applies(table_set: TableSet) -> bool:
    """Whether the set holds every controller of both loops in the loops' dimensions (what the
    controller tick runs on); a partial or synthetic set gets no tick data."""
    cfg = table_set.config
    for loop, spec in (("attitude", ATTITUDE), ("altitude", ALTITUDE)):
        for j in range(1, cfg.loop(loop).n_modes + 1):
            if (loop, j) not in table_set.controllers:
                return False
            table = table_set.controller(loop, j)
            if table.n_theta != spec.n_theta or table.n_u != spec.n_u:
                return False
    return True


def _tick_files(table_set: TableSet, precision: str, layout: str) -> tuple[str, str]:
    """``uqh_empc_tick_data.h`` / ``.c``: the controller tick's constants (:func:`tick_data`) over the
    set's descriptors and switching data (``runtime/uqh_empc_tick.h``)."""
    cfg = table_set.config
    data = tick_data(cfg, [table_set.mode_model("attitude", j) for j in range(1, cfg.attitude.n_modes + 1)])
    att, alt, sc = data.attitude, data.altitude, data.scalars
    n = data.n_attitude_modes

    def literals(values) -> str:  # exact double literals (converted once to a float compute type)
        return ", ".join(c_float(v, "double") for v in np.asarray(values, dtype=np.float64).ravel())

    header = _banner("uqh_empc_tick_data.h - the controller tick's constants for this table set.", table_set,
                     precision, layout)  # fmt: skip
    header += (
        "#ifndef UQH_EMPC_TICK_DATA_H\n#define UQH_EMPC_TICK_DATA_H\n\n#include \"uqh_empc_tick.h\"\n"
        "#include \"uqh_empc_tables.h\"\n\n#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        f'#define UQH_EMPC_CONFIG_HASH "{data.config_hash}"\n\n'
        "/* uqh_empc_controller_init(&state, &uqh_empc_tick, altitude) */\n"
        "extern const uqh_empc_tick_data uqh_empc_tick;\n\n"
        "#ifdef __cplusplus\n}\n#endif\n\n#endif /* UQH_EMPC_TICK_DATA_H */\n"
    )
    body = _banner("uqh_empc_tick_data.c - the controller tick's constants (uqh_empc.runtime.tick_data).",
                   table_set, precision, layout)  # fmt: skip
    body += '#include "uqh_empc_tick_data.h"\n\n'
    for name in ("a", "b", "gain", "steady"):
        body += f"static const uqh_empc_real att_{name}[{att[name].size}] = {{{literals(att[name])}}};\n"
    fields = {
        "n_attitude_modes": str(n), "attitude": "uqh_empc_attitude", "altitude": "uqh_empc_altitude",
        "switching": "&uqh_empc_switching_data", "att_a": "att_a", "att_b": "att_b", "att_gain": "att_gain",
        "att_steady": "att_steady", "att_q": f"{{{literals(att['q'])}}}", "att_r": f"{{{literals(att['r'])}}}",
        "att_p0": f"{{{literals(att['p0'])}}}", "att_startup": str(int(bool(att["startup"]))),
        "att_startup_tol": c_float(att["startup_tol"]), "alt_a": f"{{{literals(alt['a'])}}}",
        "alt_b": f"{{{literals(alt['b'])}}}", "alt_q": f"{{{literals(alt['q'])}}}",
        "alt_r_accel": c_float(alt["r_accel"]), "alt_r_sonar": c_float(alt["r_sonar"]),
        "alt_p0_sonar": f"{{{literals(alt['p0_sonar'])}}}", "alt_p0_no_sonar": f"{{{literals(alt['p0_no_sonar'])}}}",
        **{name: c_float(value) for name, value in sc.items()}, "config_hash": "UQH_EMPC_CONFIG_HASH",
    }  # fmt: skip
    body += "\nconst uqh_empc_tick_data uqh_empc_tick = {\n"
    body += ",\n".join(f"    .{name} = {value}" for name, value in fields.items()) + "\n};\n"
    return header, body


# -- golden vectors ------------------------------------------------------------------


def _margin(table, t: np.ndarray) -> float:
    """Smallest margin of the decisions of the evaluation at the normalised point t (in the stored
    table that serves ``table``, t mapped into its domain): the |a't - c| of the splits on the tree
    path and, at a list leaf, the margins of the candidates checked up to the one that holds t
    (laws: |max violation - list tolerance| per region; active-set: the certificate's smallest
    multiplier or slack from its slack, per set); 0 when none holds (a gap)."""
    stored, td = table.stored_unit(t[None, :])
    t = td[0]
    a = stored.arrays
    margin, k = math.inf, 0
    for _ in range(int(a["tree_depth"][0])):
        h = int(a["node_hp"][k])
        if h < 0:
            break
        row = a["tree_hp"][h]
        s = float(row[:-1] @ t)
        margin = min(margin, abs(s - float(row[-1])))
        k = int(a["node_next"][k]) + (0 if s <= row[-1] else 1)
    if int(a["node_hp"][k]) != fmt.LIST_LEAF:
        return margin
    g = int(a["node_next"][k])
    if stored.representation == "active-set":
        return min(margin, _certificate_margin(stored, g, t))
    for e in range(int(a["list_offsets"][g]), int(a["list_offsets"][g + 1])):
        v = stored.entry_violation(e, t) - stored.list_tolerance
        margin = min(margin, abs(v))
        if v <= 0:
            return margin
    return 0.0


def _certificate_margin(table, g: int, t: np.ndarray) -> float:
    """The smallest margin of the certificate decisions of list ``g``'s candidates up to the first
    one without a violation (each condition's sign and, for a negative one, its violation against
    the tolerance; scaled by ``kkt_scale``); 0 where no candidate is exact (the least violated wins)."""
    a = table.arrays
    r = a["kkt_r"][:, :-1] @ t + a["kkt_r"][:, -1]
    checked = np.flatnonzero(table._list_rows[g])
    scale = a["kkt_scale"]
    margin = math.inf
    for s in table._list_sets[table._list_set_offsets[g] : table._list_set_offsets[g + 1]]:
        rows = a["set_rows"][a["set_offsets"][s] : a["set_offsets"][s + 1]].astype(np.int64)
        lam = -np.linalg.solve(a["kkt_m"][np.ix_(rows, rows)], r[rows]) if rows.size else np.zeros(0)
        others = checked[~np.isin(checked, rows)]
        slack = r[others] + a["kkt_m"][np.ix_(others, rows)] @ lam
        values = np.concatenate([lam / scale[rows], slack / scale[others]])
        margin = min(margin, float(np.min(np.abs(values), initial=math.inf)))
        negative = -values[values < 0]
        if negative.size == 0:
            return margin
        margin = min(margin, float(np.min(np.abs(negative - table.tolerance))))
    return 0.0


def _golden(table_set: TableSet, rng: np.random.Generator) -> str:
    vectors: list[tuple[str, str, int, np.ndarray, np.ndarray, np.ndarray]] = []
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
        scale = law_scale(table)
        picked = 0
        for _ in range(50 * GOLDEN_PER_CONTROLLER):
            if picked == GOLDEN_PER_CONTROLLER:
                break
            theta = lo + (hi - lo) * rng.uniform(0.02, 0.98, size=lo.shape)
            if _margin(table, table.unit(theta)) < GOLDEN_MARGIN:
                continue
            ev = table.evaluate(theta)
            if int(ev.status[0]) != 0:
                continue
            vectors.append((loop, c_name(loop, mode), int(ev.law[0]), theta, ev.du0[0], scale))
            picked += 1
        outside = (lo + hi) / 2
        outside[0] = hi[0] + (hi[0] - lo[0])  # one box width beyond the upper face
        vectors.append((loop, c_name(loop, mode), -2, outside, np.zeros(table.n_u), scale))
    theta_text = ",\n    ".join(", ".join(c_float(x) for x in v[3]) for v in vectors)
    du0_text = ",\n    ".join(", ".join(c_float(x) for x in v[4]) for v in vectors)
    scale_text = ",\n    ".join(", ".join(c_float(x) for x in v[5]) for v in vectors)
    rows = []
    ot = od = 0
    for loop, sym, expected, theta, du0, _ in vectors:
        rows.append(f"    {{&{sym}, \"{sym}\", {theta.size}, {du0.size}, {expected}, {ot}, {od}}}")
        ot += theta.size
        od += du0.size

    cfg = table_set.config
    grid = cfg.attitude.grid
    cases = []  # (loop 0/1, a, b, previous, expected)
    values = [0.0, 0.5, -0.5]
    for e in grid.edges:
        values += [e, e - 1e-3, e + 1e-3]
    band_att = cfg.attitude.hysteresis
    for v1 in values:
        for v2 in values[:4]:
            cases.append((0, v1, v2, 0, attitude_mode(grid, v1, v2)))
            for prev in (1, grid.n_modes):
                cases.append((0, v1, v2, prev, attitude_mode(grid, v1, v2, prev, band_att)))
    tilt, band_alt = cfg.altitude.tilt_limit, cfg.altitude.hysteresis
    for phi in (0.0, tilt, -tilt, tilt - 1e-3, tilt + 1e-3, 1.0):
        for th in (0.0, -tilt + 5e-4, 0.2):
            for prev in (0, 1, 2):
                cases.append((1, phi, th, prev, altitude_mode(phi, th, tilt, prev or None, band_alt)))
    case_text = ",\n    ".join(f"{{{c[0]}, {c_float(c[1])}, {c_float(c[2])}, {c[3]}, {c[4]}}}" for c in cases)
    return (
        "/* uqh_empc_golden.h - golden vectors of the table set "
        f"{table_set.sha256}:\n"
        " * parameters sampled in each controller's box (at least GOLDEN_MARGIN from every decision of\n"
        " * their point location) with the numpy evaluator's first move and law index, one parameter\n"
        " * outside the box per controller (expected -UQH_EMPC_STATUS_OUTSIDE_BOX), and mode-selection\n"
        " * cases of uqh_empc.switching. Values in double, to compare with a tolerance relative to\n"
        " * `scale` (the largest L1 norm of the output's laws). Include in one translation unit. */\n"
        "#ifndef UQH_EMPC_GOLDEN_H\n#define UQH_EMPC_GOLDEN_H\n\n#include \"uqh_empc_tables.h\"\n\n"
        "typedef struct uqh_empc_golden {\n"
        "    const uqh_empc_controller *controller;\n    const char *name;\n"
        "    int32_t n_theta;\n    int32_t n_u;\n"
        "    int64_t expected; /* law index (>= 0) or negated status */\n"
        "    int32_t theta_offset; /* into uqh_empc_golden_theta */\n"
        "    int32_t du0_offset; /* into uqh_empc_golden_du0 and uqh_empc_golden_scale */\n"
        "} uqh_empc_golden;\n\n"
        "typedef struct uqh_empc_golden_mode {\n"
        "    int32_t loop; /* 0 attitude (a, b = phi_dot, theta_dot), 1 altitude (a, b = phi, theta) */\n"
        "    double a;\n    double b;\n    int32_t previous;\n    int32_t expected;\n"
        "} uqh_empc_golden_mode;\n\n"
        f"#define UQH_EMPC_GOLDEN_COUNT {len(vectors)}\n"
        f"#define UQH_EMPC_GOLDEN_MODE_COUNT {len(cases)}\n\n"
        f"static const double uqh_empc_golden_theta[{ot}] = {{\n    {theta_text}\n}};\n\n"
        f"static const double uqh_empc_golden_du0[{od}] = {{\n    {du0_text}\n}};\n\n"
        f"static const double uqh_empc_golden_scale[{od}] = {{\n    {scale_text}\n}};\n\n"
        f"static const uqh_empc_golden uqh_empc_golden_vectors[{len(vectors)}] = {{\n" + ",\n".join(rows) + "\n};\n\n"
        f"static const uqh_empc_golden_mode uqh_empc_golden_modes[{len(cases)}] = {{\n    {case_text}\n}};\n\n"
        "#endif /* UQH_EMPC_GOLDEN_H */\n"
    )


# -- writing ---------------------------------------------------------------------------


def _write_all(out: Path, files: dict[str, str]) -> list[Path]:
    """Write every file of ``files`` into ``out``, all or none: each goes to a temporary file beside
    its target first, and only when every one is written (and no target is something other than a
    regular file) are they renamed into place, so a failure leaves the previous export as it was."""
    targets = {name: out / name for name in files}
    for path in targets.values():
        if path.exists() and not path.is_file():
            raise IsADirectoryError(f"{path} exists and is not a regular file")
    temporary: dict[str, str] = {}
    try:
        for name, text in files.items():
            fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.", suffix=".tmp")
            temporary[name] = tmp
            with os.fdopen(fd, "w", encoding="ascii", newline="\n") as fh:
                fh.write(text)
            os.chmod(tmp, 0o644)
        for name, tmp in temporary.items():
            os.replace(tmp, targets[name])
    except BaseException:
        for tmp in temporary.values():
            Path(tmp).unlink(missing_ok=True)
        raise
    return list(targets.values())


def export_c(table_set: TableSet, out: str | Path, precision: str = "double", seed: int = GOLDEN_SEED,
             layout: str = "fast") -> ExportReport:  # fmt: skip
    """Write the C data files of ``table_set`` into the directory ``out``.

    Parameters
    ----------
    table_set : TableSet
    out : path
        Created if missing. Data files of controllers no longer in the set are removed.
    precision : {"double", "float"}
        Storage precision of the arrays (compile the runtime with ``-DUQH_EMPC_STORAGE_FLOAT``
        for ``"float"``).
    seed : int
        Seed of the golden-vector samples.
    layout : {"fast", "compact"}
        ``"fast"`` (default) writes every list entry's tested rows resolved (``list_rows``: 4
        bytes per tested row of every list entry, about twice the data of the coupled attitude
        modes, for 6-18 % faster first moves on the seed set); ``"compact"`` leaves them out (NULL: the
        evaluator walks the region's rows under the entry's mask). Same results either way.

    Returns
    -------
    ExportReport

    Raises
    ------
    ValueError
        For a bad ``precision`` or ``layout``; :class:`ExportError` for a table beyond the C limits.
    OSError
        If ``out`` cannot be created or written: then no file of ``out`` has changed (every file
        is written to a temporary name first and renamed into place only when all are written).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be 'double' or 'float'; got {precision!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be 'fast' or 'compact'; got {layout!r}")
    out = Path(out)
    files: dict[str, str] = {}
    infos: list[ControllerExport] = []
    for loop, mode in table_set.controllers:
        header, body, info = _controller_files(table_set, table_set.controller(loop, mode), precision, layout)
        files[f"{info.symbol}.h"] = header
        files[f"{info.symbol}.c"] = body
        infos.append(info)
    header, body = _set_files(table_set, infos, precision, layout)
    files["uqh_empc_tables.h"] = header
    files["uqh_empc_tables.c"] = body
    files["uqh_empc_golden.h"] = _golden(table_set, np.random.default_rng(seed))
    if _tick_applies(table_set):
        files["uqh_empc_tick_data.h"], files["uqh_empc_tick_data.c"] = _tick_files(table_set, precision, layout)
    out.mkdir(parents=True, exist_ok=True)
    written = _write_all(out, files)
    for stale in out.iterdir():
        if _OWN_FILE.match(stale.name) and stale.name not in files:
            stale.unlink()
    return ExportReport(out, precision, layout, table_set.sha256, tuple(written), tuple(infos))
