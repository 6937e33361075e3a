"""Multi-agent neural MCTS over one robot's IMDP (the paper's "Method" section).

The search is a pure function of its inputs (mctx style): :func:`search` gets the root state,
the IMDP model, the evaluator and the config, and returns a frozen :class:`SearchResult`.

Tree. A node is an IMDP state. Its children are joint actions: the first ``K`` IMDP robots
(``planning_agents``, the planning robot first) branch over every action that does not run into
an obstacle; every other robot takes the CostTracer argmax in that state. Per node the search
keeps flat arrays over its children (prior ``P``, visits ``N``, value sums ``W``, edge rewards
``R``, child ids), no per-child objects.

- Prior of a child: product of the branching robots' CostTracer probabilities of their actions,
  normalised over the children; at the root mixed as ``(1 - e) * prior + e * uniform``
  (``e = root_exploration = 0.6``).
- Selection (PUCT): ``argmax c * P * sqrt(N_node) / (1 + N) + q`` with
  ``q = minmax(R + gamma * W / N)`` over every such value seen in this tree, ``q = 0`` for
  unvisited children (MuZero). ``N_node`` counts the node's own creation plus its children's
  visits (mctx), so a fresh node picks its highest-prior child first. Ties: lowest index.
- Leaf value: the CostTracer value heads of the IMDP robots combined by ``value_combine``
  (``mean`` by default, consistent with the joint reward ``r / n``; the paper writes a sum).
  Frozen robots (reached their goal) keep the value they had (see :mod:`.imdp`).
- Backup: ``G <- R + gamma * G`` along the path, ``W += G``, ``N += 1``.
- Move: the planning robot's part of the most visited root child (ties: higher prior, then
  lowest index).

Speed. All robots of a new node are evaluated in one call, and evaluations are cached by the
robot's local :data:`~.imdp.Situation` (what its features depend on), so a situation met again
anywhere in the tree costs a dict lookup. The search is written as a generator that yields the
situations it needs evaluated and receives ``(probs, values)``; :func:`search` feeds it from one
evaluator, :func:`run_lockstep` feeds many trees with one batched call per round.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Any, Callable, Generator, Optional, Sequence

import numpy as np

from ..core.actions import NUM_ACTIONS
from .imdp import Imdp, ImdpState, Situation, situation_features, ON_GOAL_CHOICES

VALUE_COMBINE_CHOICES = ("mean", "sum")
POLICY_CHOICES = ("cost-tracer", "random")


@dataclass(frozen=True)
class MatsLpConfig:
    """Every parameter of MATS-LP, with the paper's defaults.

    Attributes:
        expansions: new tree nodes per decision (paper: 250); with a time budget, the cap.
        time_budget_ms: anytime mode: stop expanding once this many wall-clock ms are spent
            (``None``: off; then ``expansions`` alone decides, deterministically).
        planning_agents: ``K``, IMDP robots that branch over all non-blocked actions, the
            planning robot included (paper: 3).
        c_puct: exploration coefficient ``c`` (paper: 4.4).
        gamma: discount (paper: 0.96).
        root_exploration: weight of the uniform distribution mixed into the root prior (paper: 0.6).
        reward: ``r`` per robot that gets strictly closer than its best (authors: 0.1).
        imdp_radius: robots within this many BFS steps of the planner join its IMDP (5).
        obs_radius: ``R`` of the field of view (5, window 11 x 11).
        value_combine: how the IMDP robots' values make a leaf value, ``mean`` or ``sum``.
        on_goal: what a simulated robot does after reaching its goal, ``freeze`` or ``continue``.
        policy: ``cost-tracer`` (network priors and values) or ``random`` (uniform priors,
            random moves for the non-branching robots, rollout values): the paper's ablation.
        rollout_depth: steps of a random rollout (``policy="random"`` only).
        cache: reuse evaluations of repeated local situations within a decision.
    """

    expansions: int = 250
    time_budget_ms: Optional[float] = None
    planning_agents: int = 3
    c_puct: float = 4.4
    gamma: float = 0.96
    root_exploration: float = 0.6
    reward: float = 0.1
    imdp_radius: int = 5
    obs_radius: int = 5
    value_combine: str = "mean"
    on_goal: str = "freeze"
    policy: str = "cost-tracer"
    rollout_depth: int = 8
    cache: bool = True

    def __post_init__(self) -> None:
        def need(name: str, ok: bool, what: str) -> None:
            if not ok:
                raise ValueError(f"MatsLpConfig.{name} must be {what}, got {getattr(self, name)!r}")

        def is_int(v) -> bool:
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

        def is_num(v) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)

        need("expansions", is_int(self.expansions) and self.expansions >= 1, "an integer >= 1")
        need("time_budget_ms", self.time_budget_ms is None or (is_num(self.time_budget_ms) and self.time_budget_ms > 0),
             "None or a number > 0")
        need("planning_agents", is_int(self.planning_agents) and self.planning_agents >= 1, "an integer >= 1")
        need("c_puct", is_num(self.c_puct) and self.c_puct >= 0, "a number >= 0")
        need("gamma", is_num(self.gamma) and 0 < self.gamma <= 1, "a number in (0, 1]")
        need("root_exploration", is_num(self.root_exploration) and 0 <= self.root_exploration <= 1,
             "a number in [0, 1]")
        need("reward", is_num(self.reward) and self.reward > 0, "a number > 0")
        need("imdp_radius", is_int(self.imdp_radius) and self.imdp_radius >= 0, "an integer >= 0")
        need("obs_radius", is_int(self.obs_radius) and self.obs_radius >= 1, "an integer >= 1")
        need("value_combine", self.value_combine in VALUE_COMBINE_CHOICES, f"one of {VALUE_COMBINE_CHOICES}")
        need("on_goal", self.on_goal in ON_GOAL_CHOICES, f"one of {ON_GOAL_CHOICES}")
        need("policy", self.policy in POLICY_CHOICES, f"one of {POLICY_CHOICES}")
        need("rollout_depth", is_int(self.rollout_depth) and self.rollout_depth >= 0, "an integer >= 0")
        need("cache", isinstance(self.cache, bool), "true or false")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MatsLpConfig":
        """Build from a plain dict (CLI/ROS parameters); unknown keys raise ValueError naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown MatsLpConfig field(s) {unknown}; known: {sorted(known)}")
        return cls(**d)


@dataclass(frozen=True)
class SearchResult:
    """One decision.

    Attributes:
        action: the planning robot's move ``0..4``.
        visit_counts: ``int64 [num_children]`` visits of each root child.
        joint_actions: ``int64 [num_children, num_imdp_robots]`` root children's joint actions
            (planning robot in column 0, IMDP order).
        prior: ``float64 [num_children]`` root prior after mixing with uniform.
        q_values: ``float64 [num_children]`` ``R + gamma * Q`` of each root child (NaN if unvisited).
        root_values: ``float64 [num_imdp_robots]`` value estimates at the root.
        chosen_child: index of the chosen root child.
        expansions: nodes added to the tree.
        evaluations: robot situations sent to the evaluator.
        cache_hits: robot situations answered from the cache.
        tree_depth: deepest node reached.
        seconds_eval: wall seconds inside features + evaluator (as seen by this tree's driver).
        seconds_total: wall seconds of the whole search.
    """

    action: int
    visit_counts: np.ndarray
    joint_actions: np.ndarray
    prior: np.ndarray
    q_values: np.ndarray
    root_values: np.ndarray
    chosen_child: int
    expansions: int
    evaluations: int
    cache_hits: int
    tree_depth: int
    seconds_eval: float = 0.0
    seconds_total: float = 0.0


#: ``evaluate(features float32 [B, 2, m, m]) -> (probs float [B, 5], values float [B])``.
Evaluator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Yields the situations it needs, receives ``(probs [B, 5], values [B])``, returns the result.
SearchCoroutine = Generator[list, tuple, SearchResult]


def search_coroutine(model: Imdp, config: MatsLpConfig, rng: np.random.Generator,
                     root_state: ImdpState | None = None, cache: dict | None = None) -> SearchCoroutine:
    """The search as a generator (see the module docstring). ``cache``: situation -> (probs, value)."""
    t_start = time.perf_counter()
    deadline = None if config.time_budget_ms is None else t_start + config.time_budget_ms / 1000.0
    state0 = model.root if root_state is None else root_state
    n = model.n
    k = min(config.planning_agents, n)
    gamma, c_puct = float(config.gamma), float(config.c_puct)
    use_net = config.policy == "cost-tracer"
    mean_value = config.value_combine == "mean"
    if cache is None or not config.cache:
        cache = {}
    counters = [0, 0]  # evaluations, cache hits
    uniform = np.full(NUM_ACTIONS, 1.0 / NUM_ACTIONS)
    arange_k = np.arange(k)[None, :]

    # per node, indexed by node id
    states: list[ImdpState] = []
    values: list[list[float]] = []   # per robot
    prox: list[np.ndarray] = []      # int64 [nc, k] branching robots' actions
    distal: list[tuple] = []         # the other robots' actions
    prior_l: list[np.ndarray] = []
    visits: list[np.ndarray] = []
    wsum: list[np.ndarray] = []
    rew: list[np.ndarray] = []
    child: list[list[int]] = []
    total: list[int] = []
    nchild: list[int] = []
    pn: list[np.ndarray] = []        # prior / (1 + N)
    qs: list[np.ndarray] = []        # R + gamma * W / N, -inf while unvisited
    depth_of: list[int] = []

    def evaluate(state: ImdpState, parent_values: Optional[list[float]]):
        """Per-robot probs ``[n, 5]`` and values of ``state`` (generator: may yield a batch)."""
        frozen = state.frozen
        vals = [0.0] * n
        probs = np.empty((n, NUM_ACTIONS))
        if not use_net:
            probs[:] = uniform
            return probs, vals
        live = [u for u in range(n) if not frozen[u]]
        sits = model.situations(state, live)
        missing = []
        for u, s in zip(live, sits):
            hit = cache.get(s)
            if hit is None:
                missing.append((u, s))
            else:
                probs[u], vals[u] = hit
        counters[1] += len(live) - len(missing)
        if missing:
            p, v = yield [s for _, s in missing]
            counters[0] += len(missing)
            p = np.asarray(p, dtype=np.float64)
            v = np.asarray(v, dtype=np.float64)
            for i, (u, s) in enumerate(missing):
                entry = (p[i], float(v[i]))
                cache[s] = entry
                probs[u], vals[u] = entry
        for u in range(n):
            if frozen[u]:  # waits for good: a neutral factor 1 in the joint prior
                probs[u] = 1.0
                vals[u] = parent_values[u] if parent_values is not None else 0.0
        return probs, vals

    def add_node(state: ImdpState, probs: np.ndarray, vals: list[float], depth: int, root: bool) -> int:
        sets = tuple(model.allowed(state, u) for u in range(k))
        table = model.ctx.joint_table(sets)
        pri = probs[arange_k, table].prod(axis=1)
        s = pri.sum()
        pri = pri / s if s > 0 else np.full(len(table), 1.0 / len(table))
        if root:
            e = config.root_exploration
            pri = (1.0 - e) * pri + e / len(table)
        if use_net:
            dist_a = tuple(0 if state.frozen[u] else int(probs[u].argmax()) for u in range(k, n))
        else:
            dist_a = tuple(0 if state.frozen[u] else int(rng.integers(NUM_ACTIONS)) for u in range(k, n))
        nc = len(table)
        states.append(state)
        values.append(vals)
        prox.append(table)
        distal.append(dist_a)
        prior_l.append(pri)
        visits.append(np.zeros(nc))
        wsum.append(np.zeros(nc))
        rew.append(np.zeros(nc))
        child.append([-1] * nc)
        total.append(0)
        nchild.append(nc)
        pn.append(pri.copy())
        qs.append(np.full(nc, -math.inf))
        depth_of.append(depth)
        return len(states) - 1

    def leaf_value(state: ImdpState, vals: list[float]) -> float:
        if not use_net:
            return model.rollout_value(state, rng, config.rollout_depth, gamma)
        s = sum(vals)
        return s / n if mean_value else s

    probs0, vals0 = yield from evaluate(state0, None)
    add_node(state0, probs0, vals0, 0, True)
    lo, hi = math.inf, -math.inf
    expansions = 0
    max_depth = 0
    while expansions < config.expansions:
        if deadline is not None and expansions > 0 and time.perf_counter() > deadline:
            break
        node = 0
        path = []
        if hi > lo:
            inv = 1.0 / (hi - lo)
        while True:
            if nchild[node] == 1:
                j = 0
            else:
                score = (c_puct * math.sqrt(total[node] + 1)) * pn[node]
                if total[node]:
                    if hi > lo:
                        score += np.maximum(qs[node] - lo, 0.0) * inv
                    else:  # MuZero: raw values until two different ones were seen
                        qn = qs[node]
                        score += np.where(qn > -math.inf, qn, 0.0)
                j = int(score.argmax())
            path.append((node, j))
            nxt = child[node][j]
            if nxt < 0:
                break
            node = nxt
        actions = tuple(prox[node][j].tolist()) + distal[node]
        state, r, _ = model.step(states[node], actions)
        rew[node][j] = r
        probs, vals = yield from evaluate(state, values[node])
        d = depth_of[node] + 1
        new = add_node(state, probs, vals, d, False)
        child[node][j] = new
        max_depth = max(max_depth, d)
        expansions += 1
        g = leaf_value(state, vals)
        for nd, jj in reversed(path):
            nvv = visits[nd]
            nvv[jj] += 1.0
            wsum[nd][jj] += g
            total[nd] += 1
            rj = rew[nd][jj]
            q = rj + gamma * wsum[nd][jj] / nvv[jj]
            qs[nd][jj] = q
            pn[nd][jj] = prior_l[nd][jj] / (1.0 + nvv[jj])
            if q < lo:
                lo = q
            if q > hi:
                hi = q
            g = rj + gamma * g

    nv = visits[0]
    order = np.lexsort((np.arange(len(nv)), -prior_l[0], -nv))
    best = int(order[0])
    joint = np.concatenate([prox[0], np.tile(np.array(distal[0], dtype=np.int64), (len(nv), 1))], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        qv = np.where(nv > 0, rew[0] + gamma * wsum[0] / nv, np.nan)
    return SearchResult(
        action=int(prox[0][best, 0]),
        visit_counts=nv.astype(np.int64),
        joint_actions=joint,
        prior=prior_l[0].copy(),
        q_values=qv,
        root_values=np.array(values[0], dtype=np.float64),
        chosen_child=best,
        expansions=expansions,
        evaluations=counters[0],
        cache_hits=counters[1],
        tree_depth=max_depth,
        seconds_total=time.perf_counter() - t_start,
    )


def search(root_state: ImdpState | None, model: Imdp, evaluator: Evaluator, config: MatsLpConfig,
           rng: np.random.Generator, feature_ctx=None, cache: dict | None = None) -> SearchResult:
    """Run one decision's search with one evaluator (see the module docstring).

    Args:
        root_state: where to search from (``None``: ``model.root``).
        model: the robot's :class:`~.imdp.Imdp`.
        evaluator: ``features [B, 2, m, m] -> (probs [B, 5], values [B])``.
        config: :class:`MatsLpConfig`.
        rng: used only by ``policy="random"`` (random moves, rollouts).
        feature_ctx: the policy's ``FeatureContext`` for this map (built if omitted).
        cache: an optional situation cache to share (default: a fresh one for this decision).
    """
    if feature_ctx is None and config.policy == "cost-tracer":
        from ..policy.features import FeatureContext

        feature_ctx = FeatureContext(model.ctx.grid, config.obs_radius, model.ctx.cost_to_go)
    gen = search_coroutine(model, config, rng, root_state, cache)
    spent = 0.0
    try:
        request = next(gen)
        while True:
            t0 = time.perf_counter()
            answer = evaluator(situation_features(feature_ctx, request))
            spent += time.perf_counter() - t0
            request = gen.send(answer)
    except StopIteration as stop:
        result = stop.value
    return _with_eval_time(result, spent)


def run_lockstep(coroutines: Sequence[SearchCoroutine], evaluator: Evaluator, feature_ctx) -> list[SearchResult]:
    """Advance many searches together, one features + evaluator call per round for all of them.

    Every tree gets exactly the answers it would get alone (the evaluator must be row-wise
    deterministic, i.e. a row's output must not depend on the other rows of its batch).
    """
    results: list[Optional[SearchResult]] = [None] * len(coroutines)
    spent = [0.0] * len(coroutines)
    pending: list[tuple[int, list]] = []
    for i, gen in enumerate(coroutines):
        try:
            pending.append((i, next(gen)))
        except StopIteration as stop:
            results[i] = stop.value
    while pending:
        batch = [s for _, req in pending for s in req]
        t0 = time.perf_counter()
        probs, vals = evaluator(situation_features(feature_ctx, batch))
        dt = (time.perf_counter() - t0) / len(batch)
        nxt = []
        lo = 0
        for i, req in pending:
            hi = lo + len(req)
            spent[i] += dt * len(req)
            try:
                nxt.append((i, coroutines[i].send((probs[lo:hi], vals[lo:hi]))))
            except StopIteration as stop:
                results[i] = stop.value
            lo = hi
        pending = nxt
    return [_with_eval_time(r, s) for r, s in zip(results, spent)]


def _with_eval_time(result: SearchResult, seconds: float) -> SearchResult:
    from dataclasses import replace

    return replace(result, seconds_eval=seconds)
