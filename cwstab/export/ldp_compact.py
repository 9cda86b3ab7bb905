"""The precomputed LDP of a target build in its compact form: what of DAQP's workspace the QP's structure fixes.

The exported QP has ``nv`` moves and ``nc`` slacks (``nq = nv + nc`` variables), the Hessian
``blockdiag(Hn, I)`` and the general rows ``[Gn −I; Gn I]`` (``cwstab_controller.c``). DAQP's LDP of it
(``target/ldp_dump.c``) then is mostly fixed by that structure: ``Rinv = blockdiag(Rv, I)`` (packed rows; DAQP
leaves a −0 right of the diagonal in the slack columns), the lower rows of ``M`` equal the upper rows in the move
columns, each row's slack column is ∓ its row's scaling, the slacks' bound scaling is 1, the lower rows' scaling
equals the upper rows', and ``sense`` is zero. :func:`compact_ldp` checks every one of these bit for bit (signed
zeros too) on the dump and, when they hold, writes only ``Rv`` (``nv(nv+1)/2``), ``M``'s move columns of the
upper rows (``nc·nv``) and the scalings of the moves and the upper rows (``nv + nc``) — 396 B instead of 1 688 B
for the default design (float); the target's ``cwstab_init`` expands them (``CWSTAB_LDP_COMPACT``). Otherwise
the dump is written as it is. :func:`cwstab.export.firmware.precompute_ldp` also runs the expansion on the host
(``ldp_dump.c`` built with the compact file) and keeps the compact form only when it gives the dump again.
"""

from __future__ import annotations

import re
import struct

ARRAY = re.compile(r"static const (c_float|int) (cwstab_ldp_\w+)\[(\d+)\] = \{([^}]*)\};", re.S)
"""One array of the dump: type, name, length, body."""
TOKEN = re.compile(r"\(c_float\)")


def parse_dump(text: str) -> dict[str, list[str]]:
    """The dump's arrays as their literal tokens (``"-0"``, ``"0.491352707"`` ...), by name."""
    out = {}
    for _kind, name, n, body in ARRAY.findall(text):
        toks = [t.strip() for t in TOKEN.sub("", body).replace("\n", " ").split(",") if t.strip()]
        if len(toks) != int(n):
            raise ValueError(f"{name}: {len(toks)} values, expected {n}")
        out[name] = toks
    return out


def _bits(tok: str) -> bytes:
    return struct.pack("<d", float(tok))


def _same(a: str, b: str) -> bool:
    """Bit for bit (the tokens round-trip the target's precision; ``-0`` is not ``0``)."""
    return _bits(a) == _bits(b)


def _neg(tok: str) -> str:
    return tok[1:] if tok.startswith("-") else "-" + tok


def compact_parts(arrays: dict[str, list[str]], nv: int, nc: int) -> dict[str, list[str]] | None:
    """``{"cwstab_ldp_Rv", "cwstab_ldp_Mv", "cwstab_ldp_sc"}`` when the dump has the structure of the module
    docstring exactly (checked value by value), else None."""
    nq = nv + nc
    rinv, m = arrays["cwstab_ldp_Rinv"], arrays["cwstab_ldp_M"]
    sc, sense = arrays["cwstab_ldp_scaling"], arrays["cwstab_ldp_sense"]
    if len(rinv) != nq * (nq + 1) // 2 or len(m) != 2 * nc * nq or len(sc) != nq + 2 * nc:
        return None
    if any(int(s) != 0 for s in sense):
        return None
    rv, d = [], 0
    for i in range(nq):
        for j in range(i, nq):
            want = None if j < nv else "1" if i == j else "-0" if j == i + 1 else "0"
            if want is None:
                rv.append(rinv[d])
            elif not _same(rinv[d], want):
                return None
            d += 1
    if not all(_same(sc[i], "1") for i in range(nv, nq)):
        return None
    mv = []
    for i in range(nc):
        s = sc[nq + i]
        if not _same(sc[nq + nc + i], s):
            return None
        up, lo = m[i * nq : (i + 1) * nq], m[(nc + i) * nq : (nc + i + 1) * nq]
        if not all(_same(a, b) for a, b in zip(up[:nv], lo[:nv], strict=True)):
            return None
        for j in range(nv, nq):
            want_up, want_lo = (_neg(s), s) if j == nv + i else ("0", "0")
            if not (_same(up[j], want_up) and _same(lo[j], want_lo)):
                return None
        mv += up[:nv]
    return {"cwstab_ldp_Rv": rv, "cwstab_ldp_Mv": mv, "cwstab_ldp_sc": [*sc[:nv], *sc[nq : nq + nc]]}


WHAT = {
    "cwstab_ldp_Rv": "Rinv's move block, packed rows (the rest: blockdiag(Rv, I))",
    "cwstab_ldp_Mv": "M's move columns of the upper rows (the lower rows equal them)",
    "cwstab_ldp_sc": "the scaling of the moves, then of the upper rows (the lower rows' equal them)",
}


def compact_ldp(text: str, nv: int, nc: int) -> tuple[str, bool]:
    """``(header, compact)``: the dump ``text`` rewritten in the compact form, or unchanged (False)."""
    parts = compact_parts(parse_dump(text), nv, nc)
    if parts is None:
        return text, False
    lines = text[: text.index("static const")].splitlines()  # the comment, the guards, the state
    body = ["#define CWSTAB_LDP_COMPACT 1 /* cwstab/export/ldp_compact.py; checked bit for bit at export */"]
    for name, toks in parts.items():
        body.append(f"/* {WHAT[name]} */")
        rows = [", ".join(f"(c_float){t}" for t in toks[i : i + 6]) for i in range(0, len(toks), 6)]
        body.append(f"static const c_float {name}[{len(toks)}] = {{" + ",\n    ".join(rows) + "};")
    return "\n".join([*lines, *body, "#endif /* CWSTAB_QP_LDP_H */", ""]), True


__all__ = ["compact_ldp", "compact_parts", "parse_dump"]
