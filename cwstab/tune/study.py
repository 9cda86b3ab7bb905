"""The optuna study of ``cwstab tune``: storage, sampler, workers, and what the trials found.

One study lives in one optuna storage (``sqlite:///path``): every trial's parameters, objectives,
constraints and measurements (user attributes) are there, so a study resumes (``resume=True``) and any
number of processes — local (``workers``) or Dask workers (``scheduler``) — evaluate trials against it at
once, optuna's RDB storage serialising their writes. The first trial of a new study is the base design
itself (the one to beat), run before the workers start. The workers split the remaining trials evenly (each
runs at most its share) and the total number of finished trials is capped at ``n_trials``.

Seeded and reproducible: the sampler of worker w is seeded with ``tune.seed + w``; one worker and the same
seed give the same trials (several workers interleave through the storage, so their order is not fixed).
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cwstab.config import Settings
from cwstab.errors import ConfigError, CwstabError
from cwstab.model import RollModel
from cwstab.tune.evaluate import Evaluator
from cwstab.tune.space import Param, apply_params, default_params, search_space, suggest
from cwstab.tune.storage import check_trials, open_storage
from cwstab.tune.storage import one_line as _one_line
from cwstab.validate import check_int, check_scalar

OBJECTIVES = ("worst_settle_s", "chatter_Nm")
"""The two objectives, both minimised."""
CONSTRAINTS = ("grid_radius_minus_1", "not_settled_excess", "chatter_excess_Nm")
"""The constraints, feasible when <= 0 (see cwstab.tune.evaluate)."""


@dataclass(frozen=True)
class TrialRecord:
    """One finished trial as read back from the storage."""

    number: int
    params: dict[str, float | str]
    values: tuple[float, float]
    constraints: tuple[float, ...]
    attrs: dict[str, Any]
    is_default: bool
    worker: int = 0

    @property
    def feasible(self) -> bool:
        """Every constraint met."""
        return all(c <= 0.0 for c in self.constraints)


def space_digest(model: RollModel, settings: Settings) -> str:
    """What a study's trials depend on (model, every setting): a resumed study must match it."""
    blob = json.dumps({"model": [model.J, model.K, model.B, model.Td], "settings": settings.to_dict()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _sampler(settings: Settings, worker: int) -> Any:
    import optuna

    seed = settings.tune.seed + worker
    if settings.tune.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=16)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=12)


def _objective(evaluator: Evaluator, space: tuple[Param, ...], base: Settings, worker: int) -> Any:
    def objective(trial: Any) -> tuple[float, float]:
        trial.set_user_attr("worker", worker)
        params = suggest(trial, space, base.tune)
        ev = evaluator.evaluate(apply_params(base, params))
        trial.set_user_attr("eval", ev.attrs())
        cons = evaluator.constraints(ev)
        trial.set_user_attr("constraints", list(cons))
        for name, value in zip(CONSTRAINTS, cons, strict=True):
            trial.set_constraint(name, value)  # the samplers read feasibility from these
        trial.set_user_attr("params_all", params)
        return ev.worst_settle_s, ev.chatter_Nm

    return objective


@dataclass(frozen=True)
class WorkerJob:
    """What one worker process needs (picklable)."""

    storage: str
    study: str
    model: RollModel
    settings: Settings
    stderr: dict[str, float]
    n_trials: int
    timeout_s: float | None
    worker: int
    quota: int | None = None
    """Most trials this worker runs itself (the workers split the remaining trials), None = no own cap."""


def run_worker(job: WorkerJob) -> int:
    """Evaluate trials of the study until it holds ``n_trials`` finished ones (or the timeout); returns how many ran."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState
    from threadpoolctl import threadpool_limits

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with threadpool_limits(limits=1):
        storage = open_storage(job.storage)
        study = optuna.load_study(study_name=job.study, storage=storage, sampler=_sampler(job.settings, job.worker))
        space = search_space(job.settings.tune, job.settings.observer)
        evaluator = Evaluator(job.model, job.settings, job.stderr)
        done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.FAIL)))
        if done >= job.n_trials:
            return 0
        cap = MaxTrialsCallback(job.n_trials, states=(TrialState.COMPLETE, TrialState.FAIL))
        before = done
        study.optimize(
            _objective(evaluator, space, job.settings, job.worker),
            n_trials=min(job.n_trials - done, job.quota if job.quota is not None else job.n_trials),
            timeout=job.timeout_s,
            callbacks=[cap],
            catch=(CwstabError,),
        )
        after = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.FAIL)))
        return max(after - before, 0)


def create_or_load(storage_url: str, study: str, model: RollModel, settings: Settings, *, resume: bool) -> Any:
    """Create the study (its first trial queued: the base design), or load it to resume; errors in one line."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = search_space(settings.tune, settings.observer)  # an empty space is an error before anything is written
    storage = open_storage(storage_url)
    digest = space_digest(model, settings)
    names = [s.study_name for s in _summaries(storage, storage_url)]
    if study in names:
        if not resume:
            raise ConfigError(f"--study {study!r}: already in {storage_url}; pass --resume to continue it")
        st = optuna.load_study(study_name=study, storage=storage)
        if st.user_attrs.get("digest") != digest:
            raise ConfigError(
                f"--resume: study {study!r} was run with another model or settings "
                f"(digest {st.user_attrs.get('digest')} vs {digest}); use another --study"
            )
        check_trials(st, storage_url, len(CONSTRAINTS))
        _requeue_base(st, storage, settings, space)
        return st
    if resume:
        raise ConfigError(f"--resume: no study {study!r} in {storage_url}")
    st = optuna.create_study(storage=storage, study_name=study, directions=["minimize", "minimize"])
    st.set_user_attr("digest", digest)
    st.enqueue_trial(default_params(settings, space, settings.tune), user_attrs={"is_default": True})
    return st


def _requeue_base(st: Any, storage: Any, settings: Settings, space: tuple[Param, ...]) -> None:
    """A base-design trial left RUNNING by a killed run is failed and queued again (the default must be scored).

    Only when no base trial finished or waits: the "no slower than the default" rule needs its result.
    """
    from optuna.trial import TrialState

    base = [t for t in st.get_trials(deepcopy=False) if t.user_attrs.get("is_default")]
    if not base or any(t.state in (TrialState.COMPLETE, TrialState.WAITING) for t in base):
        return
    stale = [t for t in base if t.state == TrialState.RUNNING]
    if not stale:
        return
    study_id = storage.get_study_id_from_name(st.study_name)
    for t in stale:  # its process is gone (--resume continues a study no run is writing)
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, t.number)
        storage.set_trial_user_attr(trial_id, "stale", "the run evaluating it was killed; re-queued")
        storage.set_trial_state_values(trial_id, TrialState.FAIL)
    st.enqueue_trial(default_params(settings, space, settings.tune), user_attrs={"is_default": True})


def _summaries(storage: Any, url: str) -> list[Any]:
    import optuna

    try:
        return list(optuna.get_all_study_summaries(storage=storage, include_best_trial=False))
    except Exception as exc:
        raise ConfigError(f"--storage {url}: cannot read the studies ({_one_line(exc)})") from None


def run_study(
    storage_url: str,
    study: str,
    model: RollModel,
    settings: Settings,
    *,
    stderr: dict[str, float] | None = None,
    n_trials: int = 50,
    timeout_s: float | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
) -> list[TrialRecord]:
    """Run (or continue) the study until it holds ``n_trials`` finished trials; return every finished trial.

    Parameters
    ----------
    storage_url : str
        ``sqlite:///path`` of the study database.
    study : str
        Study name inside it.
    model, settings : RollModel, Settings
        Design model (the nominal plant) and base settings with ``[tune]``.
    stderr : dict, optional
        ``[stderr]`` of model.toml (widens the grid).
    n_trials : int
        Total finished trials the study should hold (a resumed study continues up to it).
    timeout_s : float, optional
        Wall-time budget of each worker, s.
    workers : int
        Local processes evaluating trials against the storage (1 = this process).
    scheduler : str, optional
        A Dask scheduler address: the workers run as Dask tasks instead of local processes.
    resume : bool
        Continue an existing study (an error if there is none); without it an existing study is an error.
    """
    n_trials = check_int("--trials", n_trials, low=1, high=1_000_000)
    workers = check_int("--workers", workers, low=1, high=256)
    if timeout_s is not None:
        timeout_s = check_scalar("--timeout", timeout_s, low=0.0, low_open=True)
    if scheduler is not None:
        from cwstab.sweep.scheduler import probe

        probe(scheduler)  # a malformed, silent or wrong address is refused before anything is written
    st = create_or_load(storage_url, study, model, settings, resume=resume)
    queued = _queued(st)
    if queued and workers > 1:
        # the queued trials (the base design) run here first: optuna's RDB storage cannot stop two processes
        # from popping the same queued trial from SQLite at once ("Cannot tell a COMPLETE trial")
        first = WorkerJob(storage_url, study, model, settings, dict(stderr or {}), min(n_trials, queued), timeout_s, 0)
        run_worker(first)
    remaining = max(n_trials - _finished(st), 0)
    quota = -(-remaining // workers)  # each worker runs its share: none is starved by a faster one
    jobs = [
        WorkerJob(storage_url, study, model, settings, dict(stderr or {}), n_trials, timeout_s, w, quota)
        for w in range(workers)
    ]
    if scheduler is not None:
        _run_dask(scheduler, jobs)
    elif workers == 1:
        run_worker(jobs[0])
    else:
        from cwstab.tune.pool import run_pool

        run_pool(run_worker, jobs)
    return read_trials(storage_url, study)


def _queued(st: Any) -> int:
    """Finished plus queued (WAITING) trials of a study."""
    from optuna.trial import TrialState

    states = (TrialState.COMPLETE, TrialState.FAIL, TrialState.WAITING)
    return len(st.get_trials(deepcopy=False, states=states)) if _waiting(st) else 0


def _finished(st: Any) -> int:
    from optuna.trial import TrialState

    return len(st.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.FAIL)))


def _waiting(st: Any) -> bool:
    from optuna.trial import TrialState

    return bool(st.get_trials(deepcopy=False, states=(TrialState.WAITING,)))


def _run_dask(scheduler: str, jobs: list[WorkerJob]) -> None:
    from cwstab.sweep.scheduler import CONNECT_TIMEOUT_S, close, connect, quiet_logs

    with quiet_logs():
        client = connect(scheduler, CONNECT_TIMEOUT_S)
        try:
            futures = [client.submit(run_worker, j, pure=False, key=f"cwstab-tune-{j.worker}") for j in jobs]
            client.gather(futures)
        except (OSError, TimeoutError, concurrent.futures.CancelledError) as exc:  # CommClosedError, a cancel
            raise ConfigError(
                f"--scheduler {scheduler}: lost the Dask scheduler ({_one_line(exc)}); the trials finished are in "
                "the storage (--resume continues the study)"
            ) from None
        finally:
            close(client)


def read_trials(storage_url: str, study: str) -> list[TrialRecord]:
    """Every complete trial of the study, in trial order."""
    import optuna
    from optuna.trial import TrialState

    st = optuna.load_study(study_name=study, storage=open_storage(storage_url, write=False))
    check_trials(st, storage_url, len(CONSTRAINTS))
    out = []
    for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        cons = t.user_attrs.get("constraints", [math.inf] * len(CONSTRAINTS))
        out.append(
            TrialRecord(
                number=t.number,
                params=dict(t.user_attrs.get("params_all", t.params)),
                values=(float(t.values[0]), float(t.values[1])),
                constraints=tuple(float(c) for c in cons),
                attrs=dict(t.user_attrs.get("eval", {})),
                is_default=bool(t.user_attrs.get("is_default", False)),
                worker=int(t.user_attrs.get("worker", 0)),
            )
        )
    return out


def pareto_front(trials: Sequence[TrialRecord]) -> list[TrialRecord]:
    """The feasible trials no other feasible trial dominates (both objectives minimised), by settle time."""
    feas = [t for t in trials if t.feasible]
    front = []
    for a in feas:
        dominated = any(
            b.values[0] <= a.values[0] and b.values[1] <= a.values[1] and b.values != a.values for b in feas
        )
        if not dominated:
            front.append(a)
    seen: set[tuple[float, float]] = set()
    uniq = []
    for t in sorted(front, key=lambda t: (t.values, t.number)):
        if t.values not in seen:
            seen.add(t.values)
            uniq.append(t)
    return uniq


def dominates_default(t: TrialRecord, default: TrialRecord | None, chatter_factor: float) -> bool:
    """Feasible, no scenario slower than the default's, and chatter within ``chatter_factor`` × the default's."""
    if default is None or not t.feasible:
        return False
    mine, ref = t.attrs.get("settle_s", {}), default.attrs.get("settle_s", {})
    no_slower = all(float(mine.get(k, math.inf)) <= float(v) + 1e-9 for k, v in ref.items())
    return no_slower and t.values[1] <= default.values[1] * chatter_factor


def choose(
    trials: Sequence[TrialRecord], front: Sequence[TrialRecord], default: TrialRecord | None, chatter_factor: float
) -> TrialRecord:
    """The chosen design: the fastest (worst settle) feasible trial that dominates the default scenario by
    scenario within the chatter cap (see :func:`dominates_default`); failing that, the fastest front design
    within the cap; failing that, the fastest front design.

    Raises
    ------
    ConfigError
        No trial met the constraints (nothing to choose).
    """
    if not front:
        raise ConfigError(
            "tune: no trial met the constraints (grid stability and the ensemble's not-settled fraction); "
            "widen the search ranges or relax [tune] max_not_settled"
        )
    better = [t for t in trials if dominates_default(t, default, chatter_factor)]
    if better:
        return min(better, key=lambda t: (t.values[0], t.values[1], t.number))
    cap = default.values[1] * chatter_factor if default is not None and math.isfinite(default.values[1]) else math.inf
    ok = [t for t in front if t.values[1] <= cap] or list(front)
    return min(ok, key=lambda t: (t.values[0], t.values[1], t.number))


def chosen_settings(base: Settings, trial: TrialRecord) -> Settings:
    """The settings of a trial's design."""
    return apply_params(base, trial.params)
