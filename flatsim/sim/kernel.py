"""The fused per-robot RK4 kernel: one compiled C step per robot, robots spread over the cores.

Each robot's whole RK4 step (the four stages unrolled, :func:`flatsim.integrate.rk4_stages`
over CasADi SX) is one SX Function built from :func:`flatsim.sim.closed_loop.robot_rates`, so
the kernel carries whatever control laws and plant are current; :func:`casadi.cse` shares the
generated model maps between the laws and the plant, and :func:`share_trig` re-emits the step
with its trigonometry shared: a parent broadcasts cos and sin of its heading at each stage, cos
and sin of a follower's bearing phi (eq 28) sit in its parameter row, and ``cos(phi +
theta_j)`` becomes the angle-sum identity, so a follower's step computes only the sin/cos pair
of its own heading per stage (4 pairs a step instead of 8). Structural parameters (law masks,
``follow``) that all robots of a kind share are compiled in as constants. CasADi generates its
C, a small driver (:data:`DRIVER`) runs a tree-level group of robots over many steps, robots in
OpenMP chunks of 8 handed out dynamically (a thread owns a robot for a whole chunk of steps,
its state in registers; a thread descheduled by other load does not hold up the group), the
step functions called directly so the compiler inlines them, and the system compiler builds
both into one cached shared library loaded with :mod:`ctypes`; NumPy buffers are passed as
pointers, nothing is converted element by element. States a law leaves constant (on the
kinematic plant with the flatness law: ``v, omega`` and the PID states) cost no arithmetic, as
CasADi folds their zero rates; they are only copied.

Order of work per chunk of steps: the leaders' groups first (they depend on no one), writing
their broadcast at each RK4 stage of each step; then each tree level's followers, reading their
parent's stage broadcasts (the child's stage ``i`` takes the parent's stage-``i`` broadcast, as
in :func:`flatsim.sim.closed_loop.closed_loop_rate`). Robots of a group are independent, so the
result does not depend on the number of threads (bit for bit).

Threads: ``FLATSIM_THREADS`` or ``os.cpu_count()``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flatsim import compiled
from flatsim.backend import CasadiBackend, CasadiExpr
from flatsim.compiled import THREADS_ENV, threads  # noqa: F401 (re-exported: the kernel's thread count)
from flatsim.integrate import rk4_stages
from flatsim.sim.closed_loop import ClosedLoop, follower_inputs, robot_rates
from flatsim.sim.exogenous import NOISE_BLOCK, Exogenous
from flatsim.sim.layout import AUX, BC, EXO, NOMINAL, STATE, N, P
from flatsim.sim.plant import Plant

if TYPE_CHECKING:
    import casadi as ca

    from flatsim.model import FloatArray

#: compiler flags; ``-fopenmp`` is dropped (one thread) when the compiler lacks OpenMP;
#: ``-fno-semantic-interposition`` lets the compiler inline the step functions and CasADi's
#: helpers (``casadi_sq``) into the driver's loop instead of calling them through the PLT
FLAGS = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fno-semantic-interposition")
OPENMP = ("-fopenmp",)
#: bytes of per-chunk buffers (stage broadcasts, exogenous columns) the chunk length aims at
CHUNK_BYTES = 64 * 2**20
#: most steps per chunk (a multiple of the noise block, so random draws are made once)
MAX_CHUNK = 8 * NOISE_BLOCK
#: a leader's plan input per stage: rows F_d..F_d''' and the snap F_d^(4), (x, y) pairs
PLAN_WIDTH = 10
#: robots per thread below which a group runs on fewer threads (a thread's share of a small
#: group is shorter than the wait for a descheduled thread at the group's closing barrier)
MIN_ROBOTS_PER_THREAD = 16
#: stage -> index of the half-step input it takes (t, t + h/2, t + h/2, t + h)
STAGE_HALF = (0, 1, 1, 2)
#: the four per-robot step kinds, ``(is_follower, has_children)``
KINDS = ((False, True), (False, False), (True, True), (True, False))


#: extra columns a parent sends per RK4 stage beside its :data:`BC` broadcast: cos and sin of
#: its heading and of its relayed frame heading (the child's reference rotates by them)
TRIG_WIDTH = 4
#: a stage's broadcast in the kernel: :data:`BC` then the :data:`TRIG_WIDTH` trig columns
BC_WIDTH = BC.size + TRIG_WIDTH
#: columns appended to a robot's parameter row in the kernel: cos and sin of its bearing phi
#: (eq 28's formation angle, constant per robot: computed once, not at every stage)
PARAM_WIDTH = P.size + 2
#: parameter columns that are structural (0/1 selections): when every robot of a kind of step
#: has the same value it is compiled in as a constant (the blends of the other laws vanish)
STRUCTURAL = (*range(P.masks.start, P.masks.stop), P.printed, P.follow_reference)


def share_trig(f: ca.Function, known: dict[tuple[int, int], tuple[tuple[int, int], tuple[int, int]]],
               angle_sum: bool = True) -> ca.Function:
    """``f`` (an SX Function) re-emitted with its trigonometry shared, same inputs and outputs.

    Walks CasADi's instruction list of ``f`` and rebuilds every operation, except:

    - ``cos``/``sin`` of an input element listed in ``known`` (``(input, element) ->
      ((input, element) of its cos, (input, element) of its sin)``) read those inputs: the
      parent's stage broadcast carries the trig of its heading, the parameter row that of phi;
    - ``cos``/``sin`` of a sum or difference ``a +- b`` whose operands' trig is already at
      hand (known or computed) use the angle-sum identity (eq 28's ``cos(phi + theta_j)`` =
      ``cos phi cos theta_j - sin phi sin theta_j``): 6 flops instead of a sin/cos pair;
    - ``cos`` and ``sin`` of one argument are computed once (a pair, not two evaluations).

    Mathematically the same function; the identity is exact but rounds differently in the last
    bit, which ``angle_sum=False`` avoids (then trig of sums is evaluated as written).
    """
    import casadi as ca

    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = [ca.SX.zeros(f.sparsity_out(i)) for i in range(f.n_out())]
    work: list[Any] = [None] * f.sz_w()
    origin: list[int] = [-1] * f.sz_w()  # instruction that defined each work slot
    defs: dict[int, tuple[int, list[int], Any]] = {}  # instruction -> (op, operand origins, expression)
    trig: dict[int, tuple[Any, Any]] = {}  # origin -> (cos, sin)
    leaf: dict[int, tuple[int, int]] = {}  # origin of an input element -> (input, element)

    def pair(o: int) -> tuple[Any, Any] | None:
        """(cos, sin) of the value defined by instruction ``o`` if at hand without new trig."""
        if o in trig:
            return trig[o]
        if o in leaf and leaf[o] in known:
            (ic, kc), (is_, ks) = known[leaf[o]]
            trig[o] = (ins[ic][kc], ins[is_][ks])
            return trig[o]
        op, operands, _ = defs[o]
        if angle_sum and op in (ca.OP_ADD, ca.OP_SUB) and len(operands) == 2:
            a, b = pair(operands[0]), pair(operands[1])
            if a is not None and b is not None:
                sign = 1 if op == ca.OP_ADD else -1
                trig[o] = (a[0] * b[0] - sign * a[1] * b[1], a[1] * b[0] + sign * a[0] * b[1])
                return trig[o]
        return None

    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op == ca.OP_OUTPUT:
            (w,), (i_out, nz) = f.instruction_input(k), f.instruction_output(k)
            outs[i_out][nz] = work[w]
            continue
        (w,) = f.instruction_output(k)
        operands: list[int] = []
        if op == ca.OP_INPUT:
            i_in, nz = f.instruction_input(k)
            expr = ins[i_in][nz]
            leaf[k] = (i_in, nz)
        elif op == ca.OP_CONST:
            expr = ca.SX(f.instruction_constant(k))
        else:
            args = f.instruction_input(k)
            operands = [origin[a] for a in args]
            if op in (ca.OP_COS, ca.OP_SIN):
                got = pair(operands[0])
                if got is None:
                    x = work[args[0]]
                    got = trig[operands[0]] = (ca.cos(x), ca.sin(x))
                expr = got[0] if op == ca.OP_COS else got[1]
            elif len(args) == 1:
                expr = ca.SX.unary(op, work[args[0]])
            else:
                expr = ca.SX.binary(op, work[args[0]], work[args[1]])
        defs[k] = (op, operands, expr)
        work[w], origin[w] = expr, k
    return ca.Function(f.name(), ins, ca.cse(outs), f.name_in(), f.name_out())


def _name(kind: tuple[bool, bool]) -> str:
    return f"flatsim_step_{'follower' if kind[0] else 'leader'}_{'parent' if kind[1] else 'leaf'}"


def robot_step(loop: ClosedLoop, is_follower: bool, has_children: bool) -> ca.Function:
    """One robot's whole RK4 step as an SX Function (eqs 28-30 references, eq 38 or 68 law, eq 9
    or eqs 20-24 plant, all through :func:`robot_rates`), its trig shared (:func:`share_trig`).

    Inputs: ``x`` (:data:`STATE`); the stage sources (a leader: the plan rows ``F_d..F_d'''``
    and the snap at ``t, t + h/2, t + h``, :data:`PLAN_WIDTH` each; a follower: its parent's
    broadcast at the four stages, ``4 BC_WIDTH``: :data:`BC` then cos and sin of the parent's
    heading and frame heading); the :data:`NOMINAL` and :data:`EXO` columns at the three
    stage times; the parameter row (:data:`P` then cos phi, sin phi: :data:`PARAM_WIDTH`).
    Outputs: ``x_next``, the stage-1 :data:`AUX` and, if ``has_children``, its own broadcast
    at the four stages (``4 BC_WIDTH``). Structural parameters uniform over ``loop``'s robots of
    this kind (:func:`fixed_parameters`) are compiled in as constants.
    """
    fixed = fixed_parameters(loop)[is_follower]
    return _robot_step(loop.plant, loop.laws, loop.epsilon, loop.pid_filter, loop.h, fixed, is_follower,
                       has_children)


def fixed_parameters(loop: ClosedLoop) -> tuple[tuple[tuple[int, float], ...], tuple[tuple[int, float], ...]]:
    """``(leaders', followers')`` structural parameters (:data:`STRUCTURAL`) that every robot of
    that kind in ``loop`` shares, as ``(column, value)`` pairs (compiled in as constants)."""
    team = loop.team
    Pm = team.param_matrix()
    out = []
    for is_follower in (False, True):
        rows = Pm[(team.parent >= 0) == is_follower]
        out.append(tuple((c, float(rows[0, c])) for c in STRUCTURAL
                         if len(rows) and bool(np.all(rows[:, c] == rows[0, c]))))
    return out[0], out[1]


@functools.lru_cache(maxsize=32)
def _robot_step(plant: Plant, laws: frozenset[str], epsilon: float, pid_filter: float, h: float,
                fixed: tuple[tuple[int, float], ...], is_follower: bool, has_children: bool) -> ca.Function:
    """:func:`robot_step`, cached per team layout (it does not depend on the team size)."""
    import casadi as ca

    B = CasadiBackend()
    x = ca.SX.sym("x", len(STATE))
    nom = [ca.SX.sym(f"nominal{i}", len(NOMINAL)) for i in range(3)]
    exo = [ca.SX.sym(f"exo{i}", len(EXO)) for i in range(3)]
    p = ca.SX.sym("p", PARAM_WIDTH)
    constant = dict(fixed)
    pc: list[CasadiExpr] = [ca.SX(constant[i]) if i in constant else p[i] for i in range(P.size)]
    if is_follower:
        sources = [ca.SX.sym("parent", 4 * BC_WIDTH)]
    else:
        sources = [ca.SX.sym(f"plan{i}", PLAN_WIDTH) for i in range(3)]
    broadcasts: list[CasadiExpr] = []
    stage = iter(range(4))  # rk4_stages calls the rate at stages 1, 2, 3, 4 in this order

    def rate(y: CasadiExpr, half: int) -> tuple[CasadiExpr, CasadiExpr]:
        """The closed-loop rate at RK4 stage ``next(stage)`` (half-step input ``half``)."""
        s = next(stage)
        assert STAGE_HALF[s] == half
        frame: list[CasadiExpr] | None
        if is_follower:
            pbc: list[CasadiExpr] = [sources[0][s * BC_WIDTH + k] for k in range(BC.size)]
            ref, frame, lead_speed = follower_inputs(B, pbc, pc)
        else:
            plan = sources[half]
            ref = [[plan[2 * r], plan[2 * r + 1]] for r in range(PLAN_WIDTH // 2)]
            frame, lead_speed = None, ca.SX(0)
        rates, aux, bc = robot_rates(B, [y[i] for i in range(len(STATE))], ref, frame, lead_speed,
                                     [nom[half][i] for i in range(len(NOMINAL))],
                                     [exo[half][i] for i in range(len(EXO))], pc, ca.SX(epsilon),
                                     ca.SX(pid_filter), laws, plant)
        heading, frame_heading = bc[BC.heading.start], bc[BC.ref_heading.start]
        trig = [ca.cos(heading), ca.sin(heading), ca.cos(frame_heading), ca.sin(frame_heading)]
        broadcasts.append(ca.vertcat(*bc, *trig))
        return ca.vertcat(*rates), ca.vertcat(*aux)

    # THE RK4, over SX: its arithmetic is the same on a CasADi vector (its stubs say ndarray)
    x_next, (_, aux) = rk4_stages(rate, x, h, 0, 1, 2)  # type: ignore[arg-type]
    outs = [x_next, aux] + ([ca.vertcat(*broadcasts)] if has_children else [])
    ins = [x, *sources, *nom, *exo, p]
    p_in = len(ins) - 1
    phi = P.l_phi.start + 1
    known = {(p_in, phi): ((p_in, P.size), (p_in, P.size + 1))}
    if is_follower:
        for s in range(4):
            for col, trig_col in ((BC.heading.start, BC.size), (BC.ref_heading.start, BC.size + 2)):
                base = s * BC_WIDTH
                known[(1, base + col)] = ((1, base + trig_col), (1, base + trig_col + 1))
    # the angle-sum identity rounds in the last bit differently from cos(phi + theta_j); the PID
    # loops (eq 68 as printed is unstable) amplify that beyond the 1e-9 agreement with NumPy, so
    # teams with a PID law evaluate the sum's trig as written
    return share_trig(ca.Function(_name((is_follower, has_children)), ins, outs), known,
                      angle_sum="pid" not in laws)


def operation_count(f: ca.Function) -> dict[str, int]:
    """``{"flops": ..., "sin": ..., "cos": ...}``: the arithmetic instructions of an SX Function
    (CasADi's own instruction list: inputs, outputs and constants are not counted)."""
    import casadi as ca

    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}
    count = {"flops": 0, "sin": 0, "cos": 0}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op in skip:
            continue
        count["flops"] += 1
        if op == ca.OP_SIN:
            count["sin"] += 1
        elif op == ca.OP_COS:
            count["cos"] += 1
    return count


# --- C: the generated step functions and the driver


DRIVER = r"""
/* ---- flatsim fused RK4 driver (flatsim/sim/kernel.py) ---- */
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#define NX {nx}
#define NAUX {naux}
#define NBC4 {nbc4}
#define NP {np}
#define NNOM {nnom}
#define NEXO {nexo}
#define SZ_ARG {sz_arg}
#define SZ_RES {sz_res}
#define SZ_IW {sz_iw}
#define SZ_W {sz_w}
typedef int (*step_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
static const double ZERO_NOMINAL[NNOM] = {{0}};

static step_fn kind_function(int kind) {{
  switch (kind) {{
{cases}
    default: return 0;
  }}
}}

/* Robots [start, stop) of one group over m steps (the first m_real advance the state; a
   step beyond them only records). Arrays are C-ordered NumPy buffers; see kernel.py. */
CASADI_SYMBOL_EXPORT int flatsim_kernel_group(
    int kind, long long start, long long stop, long long n, long long m, long long m_real, long long k0,
    long long n_half, const double* plan, const double* nominal, long long n_ol, const long long* ol_index,
    const double* exo0, const double* exoh, const double* exo1, long long n_exo,
    const double* params, const long long* parent, const long long* bc_slot, double* bcbuf, long long n_par,
    double* X, const long long* rec_slot, double* rec_x, double* rec_aux, long long* evals, int threads) {{
  step_fn f = kind_function(kind);
  int follower = kind >= 2, has_children = (kind % 2) == 0;
  long long i;
  if (!f) return 1;
#pragma omp parallel for schedule(dynamic, 8) num_threads(threads)
  for (i = start; i < stop; ++i) {{
    double x[NX], xn[NX], aux[NAUX], w[SZ_W + 1];
    casadi_int iw[SZ_IW + 1];
    const casadi_real* arg[SZ_ARG + 1];
    casadi_real* res[SZ_RES + 1];
    const double* p = params + i * NP;
    long long ol = ol_index[i], e = n_exo == n ? i : 0, j, s;
    memcpy(x, X + i * NX, sizeof x);
    for (j = 0; j < m; ++j) {{
      long long k = k0 + j, half[3], a = 0;
      for (s = 0; s < 3; ++s) half[s] = 2 * k + s < n_half ? 2 * k + s : n_half - 1;
      arg[a++] = x;
      if (follower) {{
        arg[a++] = bcbuf + (j * n_par + bc_slot[parent[i]]) * NBC4;
      }} else {{
        for (s = 0; s < 3; ++s) arg[a++] = plan + half[s] * {plan_width};
      }}
      for (s = 0; s < 3; ++s) arg[a++] = ol >= 0 ? nominal + (half[s] * n_ol + ol) * NNOM : ZERO_NOMINAL;
      arg[a++] = exo0 + (j * n_exo + e) * NEXO;
      arg[a++] = exoh + (j * n_exo + e) * NEXO;
      arg[a++] = exo1 + (j * n_exo + e) * NEXO;
      arg[a++] = p;
      res[0] = xn;
      res[1] = aux;
      res[2] = has_children ? bcbuf + (j * n_par + bc_slot[i]) * NBC4 : 0;
      switch (kind) {{  /* direct calls (inlined; the switch is hoisted out of the loop) */
{calls}
      }}
      if (rec_slot[j] >= 0) {{
        memcpy(rec_x + (rec_slot[j] * n + i) * NX, x, sizeof x);
        memcpy(rec_aux + (rec_slot[j] * n + i) * NAUX, aux, sizeof aux);
      }}
      if (j < m_real) memcpy(x, xn, sizeof x);
    }}
    memcpy(X + i * NX, x, sizeof x);
    if (evals) evals[i] += m;
  }}
  return 0;
}}

CASADI_SYMBOL_EXPORT int flatsim_kernel_openmp(void) {{
#ifdef _OPENMP
  return 1;
#else
  return 0;
#endif
}}
"""


def kernel_source(functions: dict[tuple[bool, bool], ca.Function]) -> str:
    """The C of the step ``functions`` (CasADi's code generator) followed by :data:`DRIVER`."""
    import casadi as ca

    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("flatsim_kernel.c", {"with_header": False})
        for f in functions.values():
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, "flatsim_kernel.c").read_text()
    fs = list(functions.values())
    cases = "\n".join(f"    case {KINDS.index(kind)}: return {f.name()};" for kind, f in functions.items())
    calls = "\n".join(f"        case {KINDS.index(kind)}: {f.name()}(arg, res, iw, w, 0); break;"
                      for kind, f in functions.items())
    driver = DRIVER.format(nx=len(STATE), naux=len(AUX), nbc4=4 * BC_WIDTH, np=PARAM_WIDTH, nnom=len(NOMINAL),
                           plan_width=PLAN_WIDTH,
                           nexo=len(EXO), sz_arg=max(f.sz_arg() for f in fs), sz_res=max(f.sz_res() for f in fs),
                           sz_iw=max(f.sz_iw() for f in fs), sz_w=max(f.sz_w() for f in fs), cases=cases,
                           calls=calls)
    return source + driver


def _build(source: str, name: str, flags: tuple[str, ...], what: str = "the fused C kernel") -> Path | None:
    """``source`` compiled with ``flags`` through the verified compile cache
    (:func:`flatsim.compiled.build_shared`), or None if that fails (the caller falls back)."""
    try:
        return compiled.build_shared(source, name, flags, what)
    except compiled.CompileError:
        return None


@dataclass(frozen=True)
class Kernel:
    """A loaded kernel library: its C entry point, whether it has OpenMP, where it is, and the
    layout it was built for (:meth:`step_functions` rebuilds its SX Functions on demand)."""

    group: Callable[..., int]
    openmp: bool
    path: Path
    layout: tuple[Any, ...]

    def step_functions(self) -> dict[tuple[bool, bool], ca.Function]:
        """``{(is_follower, has_children): robot step Function}`` of the groups it runs."""
        *settings, fixed, kinds = self.layout
        return {kind: _robot_step(*settings, fixed[kind[0]], *kind) for kind in kinds}


@functools.lru_cache(maxsize=16)
def _load(path: Path) -> tuple[Callable[..., int], bool]:
    lib = ctypes.CDLL(str(path))
    fn = lib.flatsim_kernel_group
    ll, vp = ctypes.c_longlong, ctypes.c_void_p
    fn.argtypes = [ctypes.c_int, ll, ll, ll, ll, ll, ll, ll, vp, vp, ll, vp, vp, vp, vp, ll, vp, vp, vp, vp, ll,
                   vp, vp, vp, vp, vp, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn, bool(lib.flatsim_kernel_openmp())


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of every Python file of the runtime and the generated model (what the kernel's C
    is generated from) and of the installed CasADi (its path, size and time): a change to any
    law re-generates the C. Found without importing anything (imports cost tenths of a second)."""
    from importlib.util import find_spec

    roots = []
    for name in ("flatsim", "flatsim._generated"):
        spec = find_spec(name)
        roots += [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    h = hashlib.sha256()
    casadi = find_spec("casadi")
    if casadi is not None and casadi.origin:
        st = Path(casadi.origin).stat()
        h.update(f"{casadi.origin}:{st.st_size}:{st.st_mtime_ns}".encode())
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def kernel_for(loop: ClosedLoop) -> Kernel | None:
    """The compiled kernel of ``loop``'s team layout, or None when no C compiler works.

    What the step depends on (plant, laws, settings, step and the kinds of groups, not the
    team size) keys a memo in this process and, with :func:`code_fingerprint`, an index file
    in the cache directory naming the library, so a later process skips building the SX
    graph and generating C. Tries OpenMP first, then a single-threaded build.
    """
    cc = compiled.compiler()
    if cc is None:
        return None
    kinds = tuple(sorted({(g.level > 0, g.has_children) for g in loop.team.groups}, key=KINDS.index))
    fixed = fixed_parameters(loop)
    layout = (loop.plant, loop.laws, loop.epsilon, loop.pid_filter, loop.h, fixed, kinds)
    return _kernel(layout, cc, str(compiled.cache_dir()))


@functools.lru_cache(maxsize=16)
def _kernel(layout: tuple[Any, ...], cc: str, cache: str) -> Kernel | None:
    """:func:`kernel_for` of one layout, compiler and cache directory."""
    *settings, fixed, kinds = layout
    plant, laws, *rest = settings  # a frozenset's repr depends on the process's string hashing: sort it
    key = hashlib.sha256(repr((code_fingerprint(), plant, sorted(laws), rest, fixed, kinds, FLAGS, OPENMP,
                               cc)).encode())
    index = Path(cache) / f"flatsim_kernel_{key.hexdigest()[:16]}.index"
    path = Path(cache) / index.read_text().strip() if index.exists() else None
    if path is not None and compiled.verify_library(path) is not None:
        path = None  # the index may only shortcut to a library that passes the cache's verification
    if path is None:
        source = kernel_source({kind: _robot_step(*settings, fixed[kind[0]], *kind) for kind in kinds})
        path = _build(source, "flatsim_kernel", FLAGS + OPENMP) or _build(source, "flatsim_kernel", FLAGS)
        if path is None:
            return None
        tmp = index.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(path.name + "\n")
        os.replace(tmp, index)
    group, openmp = _load(path)
    return Kernel(group, openmp, path, layout)


def _ptr(a: np.ndarray) -> int:
    return int(a.ctypes.data)


def _check(name: str, a: np.ndarray, shape: tuple[int, ...], dtype: type) -> None:
    """The C driver writes through raw pointers: refuse any buffer it would overrun."""
    if a.shape != shape or a.dtype != dtype or not a.flags.c_contiguous or not a.flags.writeable:
        raise ValueError(f"{name}: expected a writeable C-ordered {np.dtype(dtype).name} array of shape {shape}, "
                         f"got {a.dtype.name} {a.shape}")


def with_trig(bc: FloatArray) -> FloatArray:
    """``bc`` (``(..., BC.size)`` broadcasts) with the kernel's trig columns appended
    (``(..., BC_WIDTH)``: cos and sin of the heading, then of the frame heading)."""
    theta, frame = bc[..., BC.heading.start], bc[..., BC.ref_heading.start]
    return np.concatenate([bc, np.stack([np.cos(theta), np.sin(theta), np.cos(frame), np.sin(frame)], -1)], -1)


def chunk_steps(loop: ClosedLoop, n_par: int, n_exo: int) -> int:
    """Steps per kernel call: buffers of about :data:`CHUNK_BYTES`, a multiple of the noise
    block (random draws are made once per block), at most :data:`MAX_CHUNK`."""
    per_step = 8 * (n_par * 4 * BC_WIDTH + 3 * n_exo * len(EXO))
    blocks = max(1, min(MAX_CHUNK // NOISE_BLOCK, CHUNK_BYTES // max(1, per_step * NOISE_BLOCK)))
    return min(blocks * NOISE_BLOCK, max(1, loop.n_steps))


def integrate_kernel(kernel: Kernel, loop: ClosedLoop, X0: FloatArray, plan_jets: FloatArray, nominal: FloatArray,
                     rec_X: FloatArray, rec_aux: FloatArray, rec_steps: np.ndarray, delayed: FloatArray | None = None,
                     n_threads: int | None = None, evals: np.ndarray | None = None) -> None:
    """Run the horizon of ``loop`` with ``kernel``, writing the recorded samples in place.

    ``plan_jets`` ``(2 n_steps + 1, 4, 2)``, ``nominal`` ``(2 n_steps + 1, n_ol, 6)`` and
    ``delayed`` ``(2 n_steps + 1, n_leaders, BC.size)`` on the half-step grid; ``rec_X``
    ``(len(rec_steps), n, len(STATE))`` and ``rec_aux`` ``(len(rec_steps), n, len(AUX))``
    C-ordered float64, filled at the steps ``rec_steps`` (sorted, ending with ``n_steps``).
    ``evals``, if given, an int64 ``(n,)`` array to which each robot's count of step
    evaluations is added (the work done, for tests and the benchmark).
    """
    n_rec = len(rec_steps)
    _check("rec_X", rec_X, (n_rec, loop.team.n, len(STATE)), np.float64)
    _check("rec_aux", rec_aux, (n_rec, loop.team.n, len(AUX)), np.float64)
    if evals is not None:
        _check("evals", evals, (loop.team.n,), np.int64)
    if n_rec == 0 or rec_steps[-1] != loop.n_steps:
        raise ValueError(f"rec_steps: must end with the last step {loop.n_steps}")
    team = loop.team
    n, n_steps = team.n, loop.n_steps
    n_threads = n_threads or threads()
    # the plan rows F_d..F_d''' and its snap F_d^(4) (carried in every NOMINAL row)
    plan = np.ascontiguousarray(np.concatenate([plan_jets.reshape(len(plan_jets), 8), nominal[:, 0, N.plan_snap]],
                                               axis=1), dtype=np.float64)
    nom = np.ascontiguousarray(nominal, dtype=np.float64)
    n_half, n_ol = len(plan), nom.shape[1]
    ol_index = np.full(n, -1, dtype=np.int64)
    ol_index[team.open_loop] = np.arange(len(team.open_loop))
    has_children = np.zeros(n, dtype=bool)
    for g in team.groups:
        has_children[g.robots] = g.has_children
    bc_slot = np.where(has_children, np.cumsum(has_children) - 1, -1).astype(np.int64)
    n_par = int(has_children.sum())
    parent = np.ascontiguousarray(team.parent, dtype=np.int64)
    Pm = team.param_matrix()
    phi = Pm[:, P.l_phi.start + 1]
    params = np.ascontiguousarray(np.column_stack([Pm, np.cos(phi), np.sin(phi)]))
    exo = Exogenous(loop.perturbations, loop.h, n)
    m_chunk = chunk_steps(loop, n_par, exo.n)
    X = np.array(X0, dtype=np.float64, order="C")
    if delayed is not None:
        lead_parents = np.flatnonzero(has_children & (team.parent < 0))
        delayed = np.ascontiguousarray(delayed)
    for k0 in range(0, max(1, n_steps), m_chunk):
        m_real = min(m_chunk, n_steps - k0)
        m = m_real + (1 if k0 + m_real == n_steps else 0)  # the last chunk also records the final step
        ks = k0 + np.arange(m)
        pos = np.minimum(np.searchsorted(rec_steps, ks), len(rec_steps) - 1)
        rec_slot = np.where(rec_steps[pos] == ks, pos, -1).astype(np.int64)
        e0, eh, e1 = (np.ascontiguousarray(a) for a in exo.stages(k0, m))
        bcbuf = np.empty((m, max(1, n_par), 4 * BC_WIDTH))
        for g in team.groups:
            kind = KINDS.index((g.level > 0, g.has_children))
            n_g = g.robots.stop - g.robots.start
            group_threads = max(1, min(n_threads, n_g // MIN_ROBOTS_PER_THREAD))
            status = kernel.group(kind, g.robots.start, g.robots.stop, n, m, m_real, k0, n_half, _ptr(plan),
                                  _ptr(nom), n_ol, _ptr(ol_index), _ptr(e0), _ptr(eh), _ptr(e1), exo.n,
                                  _ptr(params), _ptr(parent), _ptr(bc_slot), _ptr(bcbuf), n_par, _ptr(X),
                                  _ptr(rec_slot), _ptr(rec_X), _ptr(rec_aux), None if evals is None else _ptr(evals),
                                  group_threads)
            if status != 0:
                raise RuntimeError(f"kernel: no step function for group kind {KINDS[kind]}")
            if delayed is not None and g.level == 0 and g.has_children:
                # followers of leaders receive the delayed broadcast, not the live one
                half = np.minimum(2 * ks[:, None] + np.array(STAGE_HALF)[None, :], n_half - 1)  # (m, 4)
                rows = delayed[half][:, :, lead_parents]  # (m, 4, n_lp, BC)
                bcbuf[:, bc_slot[lead_parents]] = with_trig(rows).transpose(0, 2, 1, 3).reshape(
                    m, len(lead_parents), -1)
