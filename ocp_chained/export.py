"""A feedback law as self-contained C code, for a real-time controller.

:func:`export_law` builds a law for a problem (:func:`~ocp_chained.laws.make_law`, with the
problem's ``[laws.NAME]`` parameters) and writes, into one result folder:

* ``NAME.c``: CasADi's code generation of the law's Functions, with every time table the
  law carries (the near-optimal laws' Riccati B-spline ``P2(t)``, its knots and
  coefficients) as static data, so the file needs only ``<math.h>``; and, appended, one
  convenience wrapper per Function with plain arguments and work arrays on the stack
  (re-entrant, thread-safe);
* ``NAME.h``: the call signatures, the dimensions as macros, the time window where the
  law's tables are defined, and CasADi's low-level interface;
* ``README.md``: what the arguments mean, the parameters the law was built with, and how to
  compile and call it.

The exported Functions are the law ``u = k(t, x, xhat, xd)`` (the problem's input: for a
tracking problem the feedback part ``v = u - u_d``, with ``u_d(t)`` exported too), the
observer ``xhat' = f(t, xhat, x, u)`` and its estimate for output feedback, the singular
surface ``g(t, x)`` where the law has one, and for a hybrid law every mode and guard (the
choice of the mode, the law's schedule, stays with the caller: the README says so).
"""
from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .arguments import as_path
from .io import ResultFolder
from .laws import HybridLaw, law_factory, law_params, make_problem_law
from .problem import as_problem

__all__ = ["CExport", "CFunction", "export_law"]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto
if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned
void volatile while""".split())


@dataclass(frozen=True)
class CFunction:
    """One exported Function.

    Attributes
    ----------
    role : str
        ``"law"``, ``"ud"``, ``"observer"``, ``"estimate"``, ``"singular"``, ``"mode:M"``
        or ``"guard:M"``.
    cname : str
        The CasADi entry point in C (``cname_eval`` is the convenience wrapper).
    inputs, outputs : tuple of (str, int)
        Argument names and lengths, in order (the time ``t`` is passed by value, the
        others as arrays).
    fn : casadi.Function
        The exported Function (dense inputs and outputs), for checks against the C code.
    """

    role: str
    cname: str
    inputs: tuple
    outputs: tuple
    fn: ca.Function

    def prototype(self):
        """The C prototype of the convenience wrapper ``cname_eval``."""
        args = [f"double {n}" if _by_value(n, k) else f"const double *{n}" for n, k in self.inputs]
        args += [f"double *{n}" for n, _ in self.outputs]
        return f"int {self.cname}_eval({', '.join(args)})"


@dataclass(frozen=True)
class CExport:
    """What :func:`export_law` wrote.

    Attributes
    ----------
    folder : Path
    source, header, readme : Path
        ``NAME.c``, ``NAME.h``, ``README.md``.
    functions : tuple of CFunction
    params : dict
        The law's parameters as used.
    t_window : tuple of float
        ``(t_min, t_max)``: where the law's time tables are defined.
    """

    folder: Path
    source: Path
    header: Path
    readme: Path
    functions: tuple
    params: dict
    t_window: tuple


def _by_value(name, length):
    return name == "t" and length == 1


def _c_ident(text, what):
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    if not _IDENT.match(name):
        name = f"law_{name}"
    if not _IDENT.match(name):
        raise ValueError(f"{what}: {text!r} gives no C identifier")
    return name


def _dense(fn, cname):
    """``fn`` renamed ``cname`` with dense column-vector outputs (same arithmetic)."""
    for i in range(fn.n_in()):
        if fn.size2_in(i) > 1 or fn.nnz_in(i) != fn.numel_in(i):
            raise ValueError(f"{fn.name()}: input {fn.name_in(i)} is not a dense vector")
    args = fn.mx_in()
    outs = [ca.densify(ca.vec(o)) for o in fn.call(args)]
    return ca.Function(cname, args, outs, fn.name_in(), fn.name_out())


def _functions(law, problem, base):
    """``[(role, casadi.Function), ...]`` of the law, in export order."""
    items = [("law", law.fn)]
    if problem.reference is not None:
        t = ca.SX.sym("t")
        items.append(("ud", ca.Function("ud", [t], [problem.reference.ud_sx(t)], ["t"], ["ud"])))
    if law.observer is not None:
        items += [("observer", law.observer.f), ("estimate", law.observer.estimate)]
    if law.singular is not None:
        items.append(("singular", law.singular))
    if isinstance(law, HybridLaw):
        items += [(f"mode:{m}", f) for m, f in law.modes.items()]
        items += [(f"guard:{m}", f) for m, f in law.guards.items()]
    out, seen = [], set()
    for role, fn in items:
        kind, _, mode = role.partition(":")
        cname = f"{base}_{kind}" + (f"_{_c_ident(mode, 'mode')}" if mode else "")
        if cname in seen:
            raise ValueError(f"law {law.name}: two exported functions would be named {cname}")
        seen.add(cname)
        dense = _dense(fn, cname)
        names = [cname, *dense.name_in(), *dense.name_out()]
        bad = [n for n in names if not _IDENT.match(n) or n in _C_KEYWORDS]
        if bad:
            raise ValueError(f"law {law.name}: {bad[0]!r} is not a usable C identifier (exported names are "
                             "made of [A-Za-z0-9_] and are not C keywords)")
        out.append(CFunction(role, cname,
                             tuple((dense.name_in(i), dense.numel_in(i)) for i in range(dense.n_in())),
                             tuple((dense.name_out(i), dense.numel_out(i)) for i in range(dense.n_out())),
                             dense))
    return out


def _generate(functions, base):
    """CasADi's ``(source, header)`` text of ``functions`` in one translation unit ``base.c``."""
    cg = ca.CodeGenerator(f"{base}.c", {"with_header": True})
    for f in functions:
        cg.add(f.fn)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            cg.generate(tmp + "/")
        except RuntimeError as exc:  # e.g. a Function with no code generation (a callback)
            raise ValueError(f"law {base}: CasADi cannot generate C code for it: "
                             f"{str(exc).strip().splitlines()[-1]}") from None
        return Path(tmp, f"{base}.c").read_text(), Path(tmp, f"{base}.h").read_text()


def _wrapper(f):
    """The C body of ``cname_eval``: argument pointers, work arrays on the stack, one call."""
    c = f.cname
    lines = [f"{f.prototype()} {{",
             f"  const casadi_real *arg[{c}_SZ_ARG];",
             f"  casadi_real *res[{c}_SZ_RES];",
             f"  casadi_int iw[{c}_SZ_IW > 0 ? {c}_SZ_IW : 1];",
             f"  casadi_real w[{c}_SZ_W > 0 ? {c}_SZ_W : 1];"]
    lines += [f"  arg[{i}] = &{n};" if _by_value(n, k) else f"  arg[{i}] = {n};" for i, (n, k) in enumerate(f.inputs)]
    lines += [f"  res[{i}] = {n};" for i, (n, _) in enumerate(f.outputs)]
    lines += [f"  return {c}(arg, res, iw, w, 0);", "}"]
    return "\n".join(lines)


def _c_comment(text):
    """``text`` safe inside a C comment ``/* ... */``: printable ASCII on one line (control
    characters and non-ASCII become ``?``), no ``*/`` or ``/*`` (split by a space), no
    trigraph (``??``)."""
    text = "".join(c if " " <= c <= "~" else "?" for c in str(text))
    while "*/" in text or "/*" in text or "??" in text:
        text = text.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
    return text


def _md_code(text):
    """``text`` inside a Markdown code span: one line, no backtick."""
    return " ".join(str(text).split()).replace("`", "'")


def _doc_comment(f, law):
    meaning = {
        "law": f"the law {law.name} ({law.title}): u = k(t, x, xhat, xd)",
        "ud": "the reference input u_d(t) of the tracking problem (the plant input is u_d + u)",
        "observer": "the observer's right-hand side xhat' = f(t, xhat, x, u) (uses x only through the output)",
        "estimate": "the observer's full-state estimate x_hat(t, xhat, x)",
        "singular": "the law's singular surface g(t, x): the law is defined while g keeps the sign of g(t0, x0)",
        "mode": "the law in mode {}",
        "guard": "the guard of mode {}: the mode ends where it reaches 0",
    }
    kind, _, mode = f.role.partition(":")
    dims = ", ".join(f"{n}[{k}]" for n, k in (*f.inputs, *f.outputs))
    return f"/* {_c_comment(meaning[kind].format(mode))}; {dims}. Returns 0 on success. */"


def export_law(problem, law_name, out_dir, **law_params_):
    """Write the law ``law_name`` of ``problem`` as self-contained C code into ``out_dir``.

    Parameters
    ----------
    problem : Problem
    law_name : str
        A registered law (``ocp-chained list``).
    out_dir : path-like
        The result folder (written as one unit, with its manifest).
    **law_params_
        The law's parameters, on top of the problem's ``[laws.NAME]`` table (a key may not
        be given in both).

    Returns
    -------
    CExport

    Raises
    ------
    TypeError
        ``problem`` not a Problem, ``law_name`` not a string, ``out_dir`` not a path (named).
    ValueError
        An unknown law or parameter, a law that does not apply, a law CasADi cannot
        generate code for, or an unusable ``out_dir``.
    """
    problem = as_problem(problem)
    law_factory(law_name, "--law")  # the law of export is named by --law (law_name in Python)
    as_path(out_dir, "out_dir")
    base = _c_ident(law_name, "--law")
    both = sorted(set(law_params(problem, law_name)) & set(law_params_))
    if both:
        raise ValueError(f"laws.{law_name}.{both[0]}: given both in the problem's [laws.{law_name}] "
                         "table and as an argument")
    with ResultFolder(out_dir, expected_bytes=64 << 20) as folder:  # checked and locked first
        law = make_problem_law(law_name, problem, **law_params_)
        functions = _functions(law, problem, base)
        source, cheader = _generate(functions, base)
        # The near-optimal laws' P2 spline is sampled on [t0, t0 + 1.02 (tf - t0)]
        # (laws.near_optimal.riccati_spline); every law is meant for the problem's horizon.
        window = (float(problem.t0), float(problem.tf))
        guard = f"OCP_CHAINED_{base.upper()}_H"
        header = "\n".join([
            f"/* {base}.h: the feedback law {_c_comment(repr(law_name))} of the problem "
            f"{_c_comment(repr(problem.name))}, exported by",
            " * ocp_chained (ocp-chained export). See README.md. */",
            f"#ifndef {guard}", f"#define {guard}", "",
            cheader.rstrip(), "",
            "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
            f"#define {base.upper()}_T_MIN {window[0]!r} /* the law's time window [s] */",
            f"#define {base.upper()}_T_MAX {window[1]!r}",
            *[f"#define {f.cname.upper()}_N_{n.upper()} {k}" for f in functions for n, k in (*f.inputs, *f.outputs)],
            *([f"extern const double {base}_xhat0[{law.nxhat}]; /* the observer's initial state */"]
              if law.observer is not None else []), "",
            *[f"{_doc_comment(f, law)}\n{f.prototype()};" for f in functions], "",
            "#ifdef __cplusplus", '} /* extern "C" */', "#endif", "", f"#endif /* {guard} */", ""])
        xhat0 = ""
        if law.observer is not None:
            values = ", ".join(repr(float(v)) for v in np.asarray(law.observer.x0, dtype=float).ravel())
            xhat0 = f"const double {base}_xhat0[{law.nxhat}] = {{{values}}};\n\n"
        wrappers = (f"\n/* ---- ocp_chained: convenience wrappers (declared in {base}.h) ---- */\n"
                    f"#include \"{base}.h\"\n\n" + xhat0 + "\n\n".join(_wrapper(f) for f in functions) + "\n")
        readme = _readme(problem, law, base, functions, window)
        paths = (folder.write_text(f"{base}.c", source + wrappers), folder.write_text(f"{base}.h", header),
                 folder.write_text("README.md", readme))
    return CExport(folder=Path(out_dir), source=paths[0], header=paths[1], readme=paths[2],
                   functions=tuple(functions), params=dict(law.params), t_window=window)


def _readme(problem, law, base, functions, window):
    tracking = problem.reference is not None
    params = "\n".join(f"| `{k}` | `{v!r}` |" for k, v in law.params.items()) or "| (none) | |"
    calls = "\n".join(f"- `{f.prototype()};`  \n  {_doc_comment(f, law)[3:-3]}" for f in functions)
    x_text = (f"the tracking error ({problem.error} error of the model's state from the reference state "
              "`xd`)" if tracking else "the state")
    hybrid = ("\nThe law is hybrid: each mode and each guard is exported, but the schedule (which "
              "mode runs when, from the initial state) is Python code of ocp_chained and is not: the "
              f"controller must switch modes itself, as `HybridLaw.segments` describes; `{base}_law` is "
              "the mode that runs once all switching is over.\n"
              if isinstance(law, HybridLaw) else "")
    return f"""# `{base}`: the feedback law `{law.name}` in C

{_md_code(law.title)}, built by ocp_chained for the problem `{_md_code(problem.name)}` (`ocp-chained export`).
`{base}.c` needs only `<math.h>`: every table of the law (e.g. a Riccati spline) is static data in it.

```sh
cc -O2 -Wall -c {base}.c          # then link {base}.o with -lm
```

## Calls

{calls}

Arguments: `t` the time [s] (the law's tables cover `{window[0]!r} <= t <= {window[1]!r}`),
`x` {x_text}, {problem.nx} entries (model states {_md_code(", ".join(problem.model.states))}),
`xhat` the observer state ({law.nxhat} entries{", initial value `" + base + "_xhat0`" if law.observer is not None else ": state feedback"}),
`xd` the reference state ({problem.nxd} entries), `u` the output ({problem.nu} entries){": the feedback part, the plant's input is `ud(t) + u`" if tracking else ""}.
Each wrapper keeps its work arrays on the stack (re-entrant); CasADi's own interface
(`{base}_law(arg, res, iw, w, mem)`, `{base}_law_work`, ...) is declared in `{base}.h` too.
{hybrid}
## Parameters the law was built with

| parameter | value |
| --- | --- |
{params}
"""
