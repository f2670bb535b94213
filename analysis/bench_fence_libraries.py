"""Benchmark: the held fence's SQP steps against general constrained solvers (scipy, IPOPT).

Usage: ``python analysis/bench_fence_libraries.py [--data DIR] [--theta theta.json]
[--max-eval 200] [--seed 0] [--problems small,experimental]``.

The problem is the exact optimizer's with ``fence="hold"`` (``mothfit.refine.held_fence``):

    maximize J(theta)  subject to  log kappa(theta) <= L = log kappa_max - margin,  |theta_j| <= bound,

with J the Eq. (11) average reward, kappa the chain's conditioning, margin
:data:`mothfit.refine.held_fence.HOLD_MARGIN` and bound :data:`mothfit.refine.optimize.DEFAULT_BOUND`.
J is not determined beyond kappa_max or where the stationary solve is not trusted
(``Objective.determined``). Three solvers share one interface, ``solver(objective, start,
budget) -> End`` (judged into a ``Run``), each on a fresh counted
:class:`mothfit.refine.objective.Objective` with the same budget of evaluations (J, its gradient,
kappa and d log kappa come from one exact gradient; a point a solver comes back to counts once):

* ``held_fence``: the exact optimizer's default path, :class:`mothfit.refine.climb.Climb` with
  ``fence="hold"`` (the barrier's first stage by L-BFGS-B, then
  :func:`mothfit.refine.held_fence.held_fence_stage`), on the shared objective;
* ``trust-constr``: scipy's ``minimize(method="trust-constr")`` with a ``NonlinearConstraint``
  on log kappa (its jacobian the exact d log kappa), ``Bounds``, BFGS for both Hessians; an
  undetermined point is given J = :data:`mothfit.refine.optimize.REJECTED_VALUE` and log
  kappa_max + 1, so that the trust region shrinks;
* ``ipopt``: IPOPT by ``cyipopt.minimize_ipopt`` (limited-memory Hessian) where cyipopt
  imports; an undetermined point raises ``cyipopt.CyIpoptEvaluationError`` from the
  objective or the constraint, IPOPT's signal to cut the step back.

Every end point, the solver's last accepted iterate, is judged by
:func:`mothfit.refine.held_fence.fence_certificate` (certified: KKT residual <= pgtol, slack >= -HOLD_TOL).

Problems: the small test forest (``tests/forest_cases.py``, from the moth weights MOTH and
from one seeded perturbation of them) with kappa_max = 1e10, where the fence is far; the
same with the ball fence of ``tests/test_held_fence.py`` (kappa replaced by
exp(|theta - start|^2), kappa_max = e^0.25), where it binds; and the experimental forest
from the moth theta of a real-data fit (``--theta``). Progress on stderr; writes the section
``fence_libraries`` of docs/benchmarks.md after each problem.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, NamedTuple

import numba
import numpy as np
from scipy.optimize import BFGS, Bounds, NonlinearConstraint, minimize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tests"))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import real_data_dir
from mothfit.evaluate.gradient import average_reward_gradient
from mothfit.features import Standardization
from mothfit.fit.theta import load_theta
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.climb import Climb
from mothfit.refine.held_fence import HOLD_MARGIN, HOLD_TOL, fence_certificate, fence_multiplier
from mothfit.refine.newton import kkt_residual
from mothfit.refine.objective import Objective
from mothfit.refine.optimize import (
    DEFAULT_BOUND,
    MAX_CONDITION,
    REJECTED_VALUE,
    OptimizeConfig,
    optimize_exact,
    perturbed_starts,
)
from mothfit.world.builder import make_world

PGTOL: float = OptimizeConfig.pgtol
warnings.filterwarnings("ignore", message="delta_grad == 0.0")  # BFGS skips an update: said once, not per step
#: The ball fence of tests/test_held_fence.py: kappa = exp(|theta - start|^2) <= e^0.25.
BALL_KAPPA_MAX: float = float(np.exp(0.25))


def log(msg: str) -> None:
    """A progress line on stderr."""
    print(msg, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Problem:
    """One held-fence problem: what an :class:`Objective` needs, its fence and its start.

    Attributes
    ----------
    name : str
    evaluate : callable
        ``evaluate(pf, theta, reward, weights, kernel, pin=...)`` -> ExactGradient.
    pf, reward, weights
        The forest's policy features, reward map and Eq. (11) weights.
    kappa_max, start : float, ndarray of shape (p,)
    """

    name: str
    evaluate: Callable
    pf: PolicyFeatures
    reward: np.ndarray
    weights: np.ndarray
    kappa_max: float
    start: np.ndarray

    @property
    def hold(self) -> float:  # L = log kappa_max - margin
        return float(np.log(self.kappa_max) - HOLD_MARGIN)

    def objective(self) -> Objective:
        """A fresh counted objective."""
        return Objective(self.evaluate, self.pf, self.reward, self.weights, None, self.kappa_max)


@dataclass(frozen=True)
class Run:
    """A solver's end on a problem, judged by :func:`fence_certificate`.

    Attributes
    ----------
    n_eval, n_undetermined : int
        Evaluations counted by the objective (the start's included); of them, points where J
        is not determined (beyond kappa_max, or an untrusted solve).
    seconds : float
    theta : ndarray
        The last accepted iterate.
    value, residual, slack, multiplier : float
        J, the KKT residual, L - log kappa and the least-squares multiplier there.
    certified : bool
        residual <= pgtol and slack >= -HOLD_TOL.
    message : str
        The solver's own stop.
    """

    n_eval: int
    n_undetermined: int
    seconds: float
    theta: np.ndarray
    value: float
    residual: float
    slack: float
    multiplier: float
    certified: bool
    message: str


class End(NamedTuple):
    """What every solver returns: its last accepted iterate and its own stop."""
    theta: np.ndarray
    message: str


class Budget(Exception):
    """The budget of evaluations is spent: a solver asked for a new point beyond it."""

class Counted:
    """The objective as the libraries see it: ``at(theta)`` is its ExactGradient, refused
    (:class:`Budget`) when the point is new and the budget spent; ``last`` the solver's
    last accepted iterate (set by its callback); a progress line every few seconds."""

    def __init__(self, problem: Problem, obj: Objective, budget: int, tag: str):
        self.problem, self.obj, self.budget, self.tag = problem, obj, int(budget), tag
        self.last, self.t0, self.shown = problem.start.copy(), time.perf_counter(), -np.inf

    def at(self, theta):
        theta = np.asarray(theta, dtype=float)
        if theta.tobytes() not in self.obj.cache and self.obj.n_eval >= self.budget:
            raise Budget
        return self.show(self.obj(theta))

    def show(self, eg):
        """eg, with a progress line when the last is 5 s old."""
        t = time.perf_counter() - self.t0
        if t - self.shown >= 5.0:
            self.shown = t
            log(f"  [{self.tag}] {self.obj.n_eval} evaluations, {t:.0f} s: J {eg.value:.6f}, condition "
                f"{eg.condition:.2e}, {self.obj.n_rejected} undetermined")
        return eg

    def log_kappa(self, eg) -> float:
        """log kappa as the certificate reads it (log max(kappa, 1)); log kappa_max + 1 where J is not determined."""
        return float(np.log(max(eg.condition, 1.0)) if self.obj.determined(eg) else np.log(self.problem.kappa_max) + 1)


# ---- the solvers: solver(objective, start, budget) -> End

def held_fence(c: Counted, start: np.ndarray, budget: int) -> End:
    """``optimize_exact``'s default path (``fence="hold"``): :class:`mothfit.refine.climb.Climb` on
    the shared counted objective, L-BFGS-B on J + mu_0 log(log kappa_max - log kappa) until an
    iteration gains less than RESTART_TOL, then :func:`held_fence_stage` with the evaluations left."""
    p = c.problem
    cfg = OptimizeConfig(max_condition=p.kappa_max, max_eval=budget)
    r = Climb(p.pf, start, p.reward, p.weights, cfg, 0, objective=c.obj).run()
    c.last = np.asarray(r.theta, dtype=float).copy()
    return End(c.last, r.message)


def trust_constr(c: Counted, start: np.ndarray, budget: int) -> End:
    """scipy's trust-constr (its interior-point method, as it picks for inequalities): -J with
    the exact gradient, log kappa <= L with the exact jacobian, the box as Bounds; BFGS
    approximations of both Hessians; stopping tolerances at pgtol."""
    zero = np.zeros(start.size)

    def fun(theta):
        eg = c.at(theta)
        return (-eg.value, -eg.gradient) if c.obj.determined(eg) else (-REJECTED_VALUE, zero)

    def jac(theta):
        eg = c.at(theta)
        return (eg.log_condition_gradient if c.obj.determined(eg) else zero)[None, :]

    def callback(intermediate_result):
        c.last = np.asarray(intermediate_result.x, dtype=float).copy()

    fence = NonlinearConstraint(lambda t: c.log_kappa(c.at(t)), -np.inf, c.problem.hold, jac=jac, hess=BFGS())
    res = minimize(fun, start, jac=True, method="trust-constr", hess=BFGS(), constraints=[fence],
                   bounds=Bounds(-DEFAULT_BOUND, DEFAULT_BOUND), callback=callback,
                   options={"gtol": PGTOL, "xtol": 1e-14, "barrier_tol": PGTOL, "maxiter": 100_000})
    return End(np.asarray(res.x, dtype=float), f"{res.message} (status {res.status}, {res.nit} iterations; its own "
                                            f"optimality {res.optimality:.1e}, barrier {res.barrier_parameter:.0e})")


def ipopt(c: Counted, start: np.ndarray, budget: int) -> End:
    """IPOPT (``cyipopt.minimize_ipopt``, limited-memory Hessian, tol pgtol): an undetermined
    point raises ``CyIpoptEvaluationError`` in the objective and the constraint (the gradient
    callbacks are only asked at points whose values were given); the last accepted iterate is
    the last point whose gradient IPOPT asked for."""
    import cyipopt

    def checked(theta):
        eg = c.at(theta)
        if not c.obj.determined(eg):
            raise cyipopt.CyIpoptEvaluationError("J is not determined here")
        return eg

    def grad(theta):
        c.last = np.asarray(theta, dtype=float).copy()
        return -checked(theta).gradient

    fence = {"type": "ineq", "fun": lambda t: np.array([c.problem.hold - c.log_kappa(checked(t))]),
             "jac": lambda t: -checked(t).log_condition_gradient[None, :]}
    res = cyipopt.minimize_ipopt(lambda t: -checked(t).value, start, jac=grad, constraints=[fence],
                                 bounds=[(-DEFAULT_BOUND, DEFAULT_BOUND)] * start.size,
                                 options={"hessian_approximation": "limited-memory", "tol": PGTOL,
                                          "max_iter": 100_000, "print_level": 0})
    return End(np.asarray(res.x, dtype=float), f"{res.message} (status {res.status})")


def _ipopt_missing() -> str | None:
    """None where cyipopt imports, else why not."""
    try:
        import cyipopt  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any failure to import is reported, not raised
        return f"{type(exc).__name__}: {exc}"


SOLVERS = {"held_fence": held_fence, "trust-constr": trust_constr, "ipopt": ipopt}


def run_solver(name: str, problem: Problem, budget: int) -> Run:
    """One solver on one problem from its start with ``budget`` evaluations, judged by
    :func:`fence_certificate` at its end point (evaluated once more, uncounted, when the
    objective no longer keeps it)."""
    obj = problem.objective()
    c = Counted(problem, obj, budget, f"{problem.name} / {name}")
    t0 = time.perf_counter()
    try:
        theta, message = SOLVERS[name](c, problem.start.copy(), budget)
    except Budget:
        theta, message = c.last, f"budget of {budget} evaluations spent"
    seconds = time.perf_counter() - t0
    key = np.asarray(theta, dtype=float).tobytes()
    eg = obj.cache[key] if key in obj.cache else problem.evaluate(problem.pf, theta, problem.reward,
                                                                  problem.weights, None)
    slack, lam, kkt = fence_certificate(theta, eg, problem.hold, DEFAULT_BOUND)
    certified = bool(obj.determined(eg) and kkt <= PGTOL and slack >= -HOLD_TOL)
    if not certified:
        message += "; " + _where(problem, theta, eg, lam, kkt) if obj.determined(eg) else "; end point undetermined"
    run = Run(int(obj.n_eval), int(obj.n_rejected), seconds, theta, float(eg.value), float(kkt), float(slack),
              float(lam), certified, message)
    log(f"[{problem.name} / {name}] {run.n_eval} evaluations, {seconds:.1f} s: J {run.value:.6f}, KKT "
        f"{kkt:.1e}, slack {slack:.1e}, multiplier {lam:.2e}, {'certified' if run.certified else 'not certified'} "
        f"({message})")
    return run


def _where(problem: Problem, theta: np.ndarray, eg, lam: float, kkt: float) -> str:
    """Where the residual sits: the weight carrying it and its distance to the bound; with the
    fence inactive by the certificate's rule, the residual it would have counted active."""
    g = np.asarray(eg.gradient, dtype=float) - lam * np.asarray(eg.log_condition_gradient, dtype=float)
    j = int(np.argmax(np.abs(g) * ((np.abs(theta) < DEFAULT_BOUND) | (np.sign(theta) != np.sign(g)))))
    out = f"residual on {problem.pf.names[j]}, {DEFAULT_BOUND - abs(theta[j]):.1e} inside its bound"
    if lam == 0.0 and problem.hold - np.log(max(eg.condition, 1.0)) < 1e-3:  # near the fence
        a = np.asarray(eg.log_condition_gradient, dtype=float)
        held = kkt_residual(theta, eg.gradient, fence_multiplier(theta, eg.gradient, a, DEFAULT_BOUND), a,
                            DEFAULT_BOUND)
        out += f"; with the fence taken as active {held:.1e}" if held < kkt else ""
    return out


# ---- the problems

def ball_fence(center: np.ndarray) -> Callable:
    """average_reward_gradient with kappa replaced by exp(|theta - center|^2) (its log's
    gradient 2 (theta - center)): a fence that binds on the small forest."""
    center = np.asarray(center, dtype=float).copy()

    def evaluate(pf, theta, reward, weights, kernel=None, pin=0):
        eg = average_reward_gradient(pf, theta, reward, weights, kernel, pin=pin)
        d = np.asarray(theta, dtype=float) - center
        return replace(eg, condition=float(np.exp(d @ d)), log_condition_gradient=2 * d)

    return evaluate


def small_problems(seed: int) -> tuple[list[Problem], str]:
    """The small forest's problems and a note on its free optimum's conditioning."""
    from forest_cases import MOTH, small_case

    pf, R, w = small_case()
    starts = {"MOTH": MOTH, f"perturbed (seed {seed})": perturbed_starts(MOTH, 1, seed=seed)[0]}
    free = optimize_exact(pf, [MOTH], R, w, OptimizeConfig(max_condition=None)).best
    k0 = average_reward_gradient(pf, MOTH, R, w).condition
    note = (f"Small forest (7 x 5 cells): kappa {k0:.2f} at MOTH; the free optimum (`max_condition=None`, "
            f"L-BFGS-B) J {free.value:.6f} at kappa {free.condition:.2f}, certificate {free.pg_norm:.1e}: kappa falls "
            f"as J climbs, so a kappa_max below the free optimum's kappa leaves the start outside the fence "
            f"(the optimizer refuses it). The binding case uses the ball fence of `tests/test_held_fence.py` instead: "
            f"kappa := exp(\\|theta - start\\|^2), kappa_max = e^0.25 (held at \\|theta - start\\|^2 <= 0.15), J the "
            f"real one.")
    out = []
    for label, s in starts.items():
        out.append(Problem(f"small, kappa_max 1e10, from {label}", average_reward_gradient, pf, R, w, MAX_CONDITION,
                           np.asarray(s, dtype=float)))
        out.append(Problem(f"small, ball fence, from {label}", ball_fence(s), pf, R, w, BALL_KAPPA_MAX,
                           np.asarray(s, dtype=float)))
    return out, note


def experimental_problem(data: str, theta_path: str) -> tuple[list[Problem], str]:
    """The experimental forest over the 8 evaluation headings, from a fit's theta."""
    tf = load_theta(theta_path)
    names, std = tuple(tf.features), Standardization.from_dict(tf.standardization)
    world = make_world("experimental", data)
    t0 = time.perf_counter()
    pf = PolicyFeatures.compile(world.table(headings="eval"), names, std)
    log(f"experimental forest: table and features {time.perf_counter() - t0:.0f} s")
    start = np.clip(tf.theta_array, -DEFAULT_BOUND, DEFAULT_BOUND)
    note = (f"Experimental forest ({world.grid.n_x} x {world.grid.n_y} cells, 8 evaluation headings), kappa_max "
            f"{MAX_CONDITION:.0e}, from the moth theta of `{theta_path}` ({', '.join(names)} = "
            f"{', '.join(f'{t:.4f}' for t in start)}).")
    return [Problem("experimental, kappa_max 1e10, from the moth theta", average_reward_gradient, pf, world.reward,
                    world.weights, MAX_CONDITION, start)], note


# ---- the report

def table(results: list[tuple[Problem, str, Run | str]]) -> str:
    """Markdown rows with the differences and ratios to held_fence on the same problem."""
    rows = [("| problem | solver | evaluations (undetermined) | seconds | J | KKT residual | slack | multiplier | "
             "certified | J - held_fence's | evaluations / held_fence | seconds / held_fence | stop |"),
            "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | --- |"]
    ref = {p.name: r for p, s, r in results if s == "held_fence" and isinstance(r, Run)}
    for p, solver, r in results:
        if isinstance(r, str):
            rows.append(f"| {p.name} | {solver} | | | | | | | not run | | | | {r} |")
            continue
        h = ref.get(p.name)
        vs = f"{r.value - h.value:+.1e} | {r.n_eval / h.n_eval:.2f} | {r.seconds / h.seconds:.2f}" if h else " | | "
        rows.append(f"| {p.name} | {solver} | {r.n_eval} ({r.n_undetermined}) | {r.seconds:.1f} | {r.value:.6f} | "
                    f"{r.residual:.1e} | {r.slack:.1e} | {r.multiplier:.2e} | {'yes' if r.certified else 'no'} | {vs} | "
                    f"{r.message.replace('|', '/')} |")
    return "\n".join(rows)


def write_doc(results, notes, budget: int, load0: float, missing: str | None) -> str:
    body = f"""## fence_libraries: the held fence against scipy's trust-constr and IPOPT (`analysis/bench_fence_libraries.py`)

Machine: {machine()}; numba threads {numba.get_num_threads()}; load average {load0:.1f} at the start,
{os.getloadavg()[0]:.1f} at the end (the machine is shared: seconds are upper bounds; evaluations are what
compares). Problem: maximize J s.t. log kappa <= log kappa_max - {HOLD_MARGIN:g}, \\|theta_j\\| <= {DEFAULT_BOUND:g};
every solver from the same start with at most {budget} evaluations of (J, gradient, kappa, d log kappa)
(one exact gradient each, counted by `mothfit.refine.objective.Objective`), judged at its last accepted
iterate by `mothfit.refine.held_fence.fence_certificate` (certified: KKT residual <= {PGTOL:g}, slack >=
-{HOLD_TOL:g}). held_fence: the exact optimizer's default (`fence="hold"`); trust-constr: scipy's
interior point, BFGS Hessians, undetermined points given J = {REJECTED_VALUE:g}; ipopt: cyipopt,
limited-memory Hessian, undetermined points raising `CyIpoptEvaluationError`
({'cyipopt imported' if missing is None else 'not run: cyipopt does not import here, ' + missing}).

{chr(10).join(notes)}

{table(results)}
"""
    update_section("fence_libraries", body)
    return body


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--theta", default="out/real/theta.json",
                    help="the moth theta of a real-data fit (python -m mothfit.path --lambdas --data DIR)")
    ap.add_argument("--max-eval", type=int, default=200, help="evaluations of each solver (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the small forest's perturbed start (default 0)")
    ap.add_argument("--problems", default="small,experimental", help="small, experimental or both (default)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    missing = _ipopt_missing()
    solvers = [s for s in SOLVERS if s != "ipopt" or missing is None]
    results, notes = [], []
    for kind in [k.strip() for k in args.problems.split(",") if k.strip()]:
        if kind not in ("small", "experimental"):
            raise SystemExit(f"--problems takes small and experimental. Got {kind!r} instead.")
        problems, note = small_problems(args.seed) if kind == "small" else experimental_problem(args.data, args.theta)
        notes.append(note)
        for p in problems:
            eg = p.evaluate(p.pf, p.start, p.reward, p.weights, None)  # compiles; not counted
            log(f"{p.name}: J {eg.value:.6f}, kappa {eg.condition:.3e} at the start")
            for s in solvers:
                results.append((p, s, run_solver(s, p, args.max_eval)))
            if missing is not None:
                results.append((p, "ipopt", "cyipopt does not import (above)"))
        body = write_doc(results, notes, args.max_eval, load0, missing)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
