"""Multi-agent neural MCTS over one robot's IMDP (the paper's "Method" section).

The search is a pure function of its inputs (mctx style): :func:`search` gets the root state,
the IMDP model, the evaluator and the config, and returns a frozen :class:`SearchResult`.

Tree. A node is an IMDP state. Its children are joint actions: the first ``K`` IMDP robots
(``planning_agents``, the planning robot first) branch over every action that does not run into
an obstacle; every other robot takes the CostTracer argmax in that state. The statistics (prior ``P``,
visits ``N``, value sums ``W``, edge rewards ``R``, child ids, ...) live in a
:mod:`.puct_tree`, flat arrays in C (or flat lists in Python where the C tree was not built),
filled only once the selection passes through a node; this module keeps what is about IMDP
states (evaluations, transitions, the joint actions of each node's children).

- Prior of a child: product of the branching robots' CostTracer probabilities of their actions,
  normalised over the children; at the root mixed as ``(1 - e) * prior + e * uniform``
  (``e = root_exploration = 0.6``).
- Selection (PUCT): ``argmax c * P * sqrt(N_node) / (1 + N) + q`` with
  ``q = minmax(R + gamma * W / N)`` over every such value seen in this tree, ``q = 0`` for
  unvisited children (MuZero). ``N_node`` counts the node's own creation plus its children's
  visits (mctx), so a fresh node picks its highest-prior child first. Ties: lowest index.
- Leaf value: the CostTracer value heads of the IMDP robots combined by ``value_combine``
  (``mean`` by default, consistent with the joint reward ``r / n``; the paper writes a sum).
  A robot that reaches its goal in the IMDP has an unknown next goal: the edge that takes it
  there pays, on top of the reward, ``gamma * weight * v`` with ``v`` its value one step
  before, and it counts 0 in every later leaf (so delaying a goal never looks free, and a
  finished robot's worth does not decay as the tree deepens below it).
- Backup: ``G <- R + gamma * G`` along the path, ``W += G``, ``N += 1``.
- Move: the planning robot's part of the most visited root child (ties: higher prior, then
  lowest index); the planner (:mod:`.mats_lp`) may instead draw from the root visits when its
  observation recurs (``cycle_breaking``).

Speed. All robots of a new node are evaluated in one call, and evaluations are cached by the
robot's local situation (what its features depend on: cell, goal, clipped ``d_best``, robots in
its window), so a situation met again costs a dict lookup (:class:`SituationCache`); the cache
may live for one decision, one robot or a whole in-process fleet (``cache``), which changes no
decision because the network is a function of the situation. A state met again in the same
tree (in a crowd about half of the new nodes: blocked moves are waits, and waits commute)
reuses its evaluation, its children's priors and its transitions; the nodes keep their own
statistics, so the tree is the same tree. Selection scores only the visited children plus the
best unvisited one (every unvisited child scores ``A * P``; ``P / (1 + N)`` is kept by the
backup), so a node costs O(visited) operations; the selection and backup loops run in C.

Memory is laid out for Python's cyclic garbage collector, which is paused during a decision:
what outlives a decision (situation cache entries, distance fields, window tables) is plain
ints, floats, arrays and tuples of them, which the collector stops walking after one pass.

The search is a generator that yields the situation keys it needs evaluated and receives
``(probs, values)``; :func:`search` feeds it from one evaluator, :func:`run_lockstep` feeds
many trees with one features + network call per round.
"""

from __future__ import annotations

import gc
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Generator, Optional, Sequence

import numpy as np

from ..core.config import config_from_dict
from ..core.observation import DEFAULT_OBS_RADIUS
from ..policy.features import normalisation_of
from .imdp import ON_GOAL_CHOICES, PROGRESS_CHOICES, Imdp, ImdpState
from .puct_tree import TREE_CHOICES, make_tree
from .search_states import Children, SituationCache, StateTable, children_of

VALUE_COMBINE_CHOICES = ("mean", "sum")
POLICY_CHOICES = ("cost-tracer", "random")
CACHE_CHOICES = ("off", "decision", "robot", "fleet")
GUIDANCE_CHOICES = ("shortest", "congestion")
GUIDE_OTHERS_CHOICES = ("goal", "static")
#: ``MatsLpConfig.prior_below`` of a timed (anytime) search unless set.
TIMED_PRIOR_BELOW = 32


@dataclass(frozen=True)
class MatsLpConfig:
    """Every parameter of MATS-LP, with the paper's defaults (``cycle_breaking``, not in the paper, excepted).

    Attributes:
        expansions: new tree nodes per decision (paper: 250); with a time budget, the cap.
        time_budget_ms: anytime mode: stop expanding once this many wall-clock ms are spent
            (``None``: off; then ``expansions`` alone decides, deterministically). A fleet of
            ``n`` planners deciding together (``act_batch``) shares ``n`` times this.
        planning_agents: ``K``, IMDP robots that branch over all non-blocked actions, the
            planning robot included (paper: 3).
        c_puct: exploration coefficient ``c`` (paper: 4.4).
        gamma: discount (paper: 0.96).
        root_exploration: weight of the uniform distribution mixed into the root prior (paper: 0.6).
        reward: ``r`` per robot that gets strictly closer than its best (authors: 0.1).
        imdp_radius: robots within this many BFS steps of the planner join its IMDP (5).
        obs_radius: ``R`` of the field of view (5, window 11 x 11).
        value_combine: how the IMDP robots' values make a leaf value, ``mean`` or ``sum``.
        on_goal: what a simulated robot does after reaching its goal: ``vanish``, ``freeze`` or
            ``continue`` (see :mod:`.imdp`).
        policy: ``cost-tracer`` (network priors and values) or ``random`` (uniform priors,
            random moves for the non-branching robots, rollout values): the paper's ablation.
        rollout_depth: steps of a random rollout (``policy="random"`` only).
        cache: where evaluations of repeated local situations are reused: ``off``,
            ``decision`` (within one search), ``robot`` (also across this robot's steps) or
            ``fleet`` (also across the robots of one in-process fleet). The network is a pure
            function of the situation, so the scope changes speed, never a decision.
        cache_entries: a persistent cache is emptied between decisions once it holds this many.
        tree: the search tree's implementation, ``auto`` (C when built, else Python), ``c`` or
            ``python``; both make the same decisions, bit for bit (:mod:`.puct_tree`).
        cycle_breaking: not in the paper (``0`` is the paper's move rule); default 8. With
            ``N > 0`` a planner whose observation (and ``d_best``) equals one of its last ``N``
            samples its move from the root visits of its own actions instead of taking the most
            visited child: with the CostTracer policy the search is deterministic, so a fleet
            state that recurs would otherwise repeat for good (a livelock; see
            docs/benchmark_history.md, one-cell mazes). A first sight of an observation always gets
            the paper's move.
        prior_below: not in the paper. A search that made fewer than this many expansions
            draws the move from the network's policy for this robot (the root prior, unmixed and
            marginalised) instead of taking the most visited child, which a tree that small
            barely ranks. ``None`` (default): :data:`TIMED_PRIOR_BELOW` for a timed search (a
            ``time_budget_ms`` or a step deadline: the anytime mode, whose tree a tight deadline
            keeps small) and 0 (the paper's rule) for a fixed-expansion search, whose size the
            user chose. Measured: warehouse x128, 512 steps, 6 expansions: 0.865 with the paper's
            rule, 1.340 with 32 (docs/BENCHMARKS.md).
        guidance: not in the paper. What the planning robot's IMDP target is: ``shortest`` (the
            paper: its goal; the cost channel and the progress reward are BFS distances to it)
            or ``congestion`` (Follower's path layer, from this robot's own observations only:
            it counts the robots it has seen per cell since its goal was assigned, re-plans a
            :class:`~mats_ros.core.congestion.CongestionPaths` A* path every decision, entry cost static
            penalty + ``dynamic_weight`` * seen count, and steers toward the path cell
            ``lookahead`` ahead, as ``follower-ct`` does for the policy alone).
        lookahead: with ``congestion``, how many path cells ahead the subgoal lies (1 = the next
            cell; the goal when the path is shorter).
        dynamic_weight: with ``congestion``, the weight of a seen count in the path's entry cost.
        lanes: with ``congestion``, the path's surcharge for a move against the map's one-way
            lane pattern (:func:`~mats_ros.core.congestion.against_lane`: even rows east, odd
            rows west, even columns south, odd columns north); 0 = no lanes.
        guide_others: with ``congestion``, the other IMDP robots' targets: ``goal`` (their
            observed goals, plain distance) or ``static`` (the cell ``lookahead`` along their
            least static-penalty path: what their own planners would do, minus their memory,
            which this robot cannot observe).
        progress: with ``congestion``, what a guided robot's progress reward measures:
            ``subgoal`` (getting closer than its best to the subgoal; the network's progress
            signal still shows its stagnation toward its goal) or ``goal`` (the goal distance,
            as the paper; only the cost channel points at the subgoal).
        escape_after: not in the paper; with ``congestion``, the jam escape
            (:mod:`mats_ros.core.escape`): after this many steps without getting closer to its
            goal the robot's IMDP target becomes the least crowded cell within
            ``escape_radius`` moves that it can reach around the robots it sees, for at most
            ``escape_hold`` steps (until it stands there or gets closer to its goal than ever).
            ``0`` (default): off.
        escape_radius, escape_hold: see ``escape_after``.
        parked_after: not in the paper; with ``congestion``, a cell where this robot has seen a
            robot in this many consecutive observations counts as parked
            (:class:`~mats_ros.core.congestion.ParkedRobots`) and costs ``parked_weight``
            more to enter on the path; ``0`` (default): off.
        parked_weight: see ``parked_after`` (penalised steps, ``>= 0``).
    """

    expansions: int = 250
    time_budget_ms: Optional[float] = None
    planning_agents: int = 3
    c_puct: float = 4.4
    gamma: float = 0.96
    root_exploration: float = 0.6
    reward: float = 0.1
    imdp_radius: int = 5
    obs_radius: int = DEFAULT_OBS_RADIUS
    value_combine: str = "mean"
    on_goal: str = "vanish"
    policy: str = "cost-tracer"
    rollout_depth: int = 8
    cache: str = "fleet"
    cache_entries: int = 200_000
    tree: str = "auto"
    cycle_breaking: int = 8
    prior_below: Optional[int] = None
    guidance: str = "shortest"
    lookahead: int = 3
    dynamic_weight: float = 1.0
    lanes: float = 0.0
    guide_others: str = "goal"
    progress: str = "subgoal"
    escape_after: int = 0
    escape_radius: int = 5
    escape_hold: int = 8
    parked_after: int = 0
    parked_weight: float = 10.0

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
        need("cache", self.cache in CACHE_CHOICES, f"one of {CACHE_CHOICES}")
        need("cache_entries", is_int(self.cache_entries) and self.cache_entries >= 1, "an integer >= 1")
        need("tree", self.tree in TREE_CHOICES, f"one of {TREE_CHOICES}")
        need("cycle_breaking", is_int(self.cycle_breaking) and self.cycle_breaking >= 0, "an integer >= 0")
        need("prior_below", self.prior_below is None or (is_int(self.prior_below) and self.prior_below >= 0),
             "None or an integer >= 0")
        need("guidance", self.guidance in GUIDANCE_CHOICES, f"one of {GUIDANCE_CHOICES}")
        need("lookahead", is_int(self.lookahead) and self.lookahead >= 1, "an integer >= 1")
        need("dynamic_weight", is_num(self.dynamic_weight) and self.dynamic_weight >= 0, "a number >= 0")
        need("lanes", is_num(self.lanes) and self.lanes >= 0, "a number >= 0")
        need("guide_others", self.guide_others in GUIDE_OTHERS_CHOICES, f"one of {GUIDE_OTHERS_CHOICES}")
        need("progress", self.progress in PROGRESS_CHOICES, f"one of {PROGRESS_CHOICES}")
        need("escape_after", is_int(self.escape_after) and self.escape_after >= 0, "an integer >= 0")
        need("escape_after", self.escape_after == 0 or self.guidance == "congestion",
             "0 unless guidance is 'congestion' (the escape replaces the guided target)")
        need("escape_radius", is_int(self.escape_radius) and self.escape_radius >= 1, "an integer >= 1")
        need("escape_hold", is_int(self.escape_hold) and self.escape_hold >= 1, "an integer >= 1")
        need("parked_after", is_int(self.parked_after) and self.parked_after >= 0, "an integer >= 0")
        need("parked_after", self.parked_after == 0 or self.guidance == "congestion",
             "0 unless guidance is 'congestion' (it changes the guided path)")
        need("parked_weight", is_num(self.parked_weight) and self.parked_weight >= 0, "a number >= 0")

    def prior_threshold(self, timed: bool) -> int:
        """The ``prior_below`` in force for a search that was (``timed``) or was not under a clock."""
        if self.prior_below is not None:
            return int(self.prior_below)
        return TIMED_PRIOR_BELOW if timed else 0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MatsLpConfig":
        """Build from a plain dict (CLI/ROS parameters); unknown keys raise ValueError naming them."""
        return config_from_dict(cls, d, "mats-lp")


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
        distinct_states: different IMDP states among the tree's nodes (fewer than the nodes
            when states repeat and are reused; equal with ``cache="off"``).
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
    distinct_states: int = 0
    seconds_eval: float = 0.0
    seconds_total: float = 0.0


#: ``evaluate(features float32 [B, 2, m, m]) -> (probs float [B, 5], values float [B])``; an optional
#: ``normalisation`` attribute names the features it expects (see :func:`~mats_ros.policy.features.normalisation_of`).
Evaluator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Yields the situation keys it needs evaluated (:meth:`.imdp.Imdp.situation_keys`), receives
#: ``(probs [B, 5], values [B])``, returns the result.
SearchCoroutine = Generator[list, tuple, SearchResult]


def search_coroutine(model: Imdp, config: MatsLpConfig, rng: np.random.Generator,
                     root_state: ImdpState | None = None, cache: "SituationCache | None" = None,
                     deadline: float | None = None) -> SearchCoroutine:
    """The search as a generator (see the module docstring); ``cache`` is shared evaluations
    (default: a fresh one for this decision; ignored with ``config.cache == "off"``).
    ``deadline``: a ``time.perf_counter()`` instant after which no expansion starts (the first
    always does); default: ``config.time_budget_ms`` from now, if set."""
    t_start = time.perf_counter()
    if deadline is None and config.time_budget_ms is not None:
        deadline = t_start + config.time_budget_ms / 1000.0
    n = model.n
    k = min(config.planning_agents, n)
    gamma = float(config.gamma)
    use_net = config.policy == "cost-tracer"
    reuse = config.cache != "off"  # situations across the cache, states within the tree
    # A state met again anywhere in the tree (about half of the new nodes in a crowd: waits and
    # blocked moves lead to the same place) reuses its evaluation, its children (priors, the
    # others' moves) and its transitions, which are functions of the state alone (not with
    # random moves for the others, drawn per node). Every node keeps its own statistics.
    reuse_children = reuse and use_net
    table = StateTable(model, use_net, 1.0 / n if config.value_combine == "mean" else 1.0, reuse, cache)
    add_state, find_state = table.add, table.find
    s_state, s_vals, s_leaf, s_live, s_children = table.states, table.values, table.leaf, table.live, table.children
    transition: dict[tuple[int, int], tuple[int, float]] = {}  # (state id, child) -> (state id, reward)
    weight = table.weight
    step = model.step

    # Per node (index = node id, as in the tree): its state id, depth and, once opened, children.
    tree = make_tree(config.c_puct, gamma, config.tree)
    select, open_children, expand = tree.select, tree.open, tree.expand
    node_state: list[int] = []
    node_depth: list[int] = []
    node_children: list[Optional[Children]] = []

    sid0 = yield from add_state(model.root if root_state is None else root_state)
    node_state.append(sid0)
    node_depth.append(0)
    node_children.append(None)
    expansions = 0
    max_depth = 0
    while expansions < config.expansions:
        if deadline is not None and expansions > 0 and time.perf_counter() > deadline:
            break
        node, j = select()
        sid = node_state[node]
        if j < 0:  # a leaf until now: give it its children (the root's prior is its own)
            if node == 0:
                got = children_of(table, sid, model, k, rng, config.root_exploration)
            else:
                got = s_children[sid]
                if got is None:
                    got = children_of(table, sid, model, k, rng)
                    if reuse_children:
                        s_children[sid] = got
            node_children[node] = got
            j = open_children(node, got.prior, got.order)
        known = transition.get((sid, j)) if reuse_children else None
        if known is None:
            children = node_children[node]
            state, r, newly = step(s_state[sid], tuple(children.branching[j].tolist()) + children.others)
            for robot in newly:
                # Reached its goal: its next goal is unknown, so what it would earn from then on is
                # paid now as the value it had one step before (never discounted further).
                r += gamma * weight * s_vals[sid][robot]
            csid = find_state(state) if reuse else None
            if csid is None:
                csid = yield from add_state(state)
            else:
                table.cache_hits += s_live[csid]
            if reuse_children:
                transition[sid, j] = (csid, r)
        else:
            csid, r = known
            table.cache_hits += s_live[csid]
        d = node_depth[node] + 1
        node_state.append(csid)
        node_depth.append(d)
        node_children.append(None)
        if d > max_depth:
            max_depth = d
        expansions += 1
        g = s_leaf[csid] if use_net else model.rollout_value(s_state[csid], rng, config.rollout_depth, gamma)
        expand(r, g)
    return root_result(tree, node_children[0], s_vals[sid0], expansions, max_depth, table,
                       time.perf_counter() - t_start)


def root_result(tree, children: Children, root_values: Sequence[float], expansions: int, max_depth: int,
                table: StateTable, seconds: float) -> SearchResult:
    """The :class:`SearchResult` of a finished search: the move is the planning robot's part of
    the most visited root child (ties: higher prior, then lowest index).

    Args:
        tree: the search tree (its root, node 0, opened).
        children: the root's :class:`~.search_states.Children`.
        root_values: per IMDP robot value at the root.
        expansions, max_depth: nodes added and the deepest depth reached.
        table: the search's states (counts of evaluations, cache hits, distinct states).
        seconds: wall seconds of the search.
    """
    n_root, q_root, p_root = tree.stats(0)
    nv = np.array(n_root)
    prior0 = np.array(p_root)
    order = np.lexsort((np.arange(len(nv)), -prior0, -nv))
    best = int(order[0])
    joint = np.concatenate([children.branching, np.tile(np.array(children.others, dtype=np.int64), (len(nv), 1))],
                           axis=1)
    return SearchResult(
        action=int(children.branching[best, 0]),
        visit_counts=nv.astype(np.int64),
        joint_actions=joint,
        prior=prior0,
        q_values=np.where(nv > 0, np.array(q_root), np.nan),
        root_values=np.array(root_values, dtype=np.float64),
        chosen_child=best,
        expansions=expansions,
        evaluations=table.evaluations,
        cache_hits=table.cache_hits,
        tree_depth=max_depth,
        distinct_states=len(table),
        seconds_total=seconds,
    )


def search(root_state: ImdpState | None, model: Imdp, evaluator: Evaluator, config: MatsLpConfig,
           rng: np.random.Generator, cache: SituationCache | None = None) -> SearchResult:
    """Run one decision's search with one evaluator (see the module docstring).

    Args:
        root_state: where to search from (``None``: ``model.root``).
        model: the robot's :class:`~.imdp.Imdp`.
        evaluator: ``features [B, 2, m, m] -> (probs [B, 5], values [B])``.
        config: :class:`MatsLpConfig`.
        rng: used only by ``policy="random"`` (random moves, rollouts).
        cache: an optional situation cache to share (default: a fresh one for this decision).
    """
    gen = search_coroutine(model, config, rng, root_state, cache)
    features = model.ctx.features
    norm = normalisation_of(evaluator)
    spent = 0.0
    with _collector_paused():
        try:
            request = next(gen)
            while True:
                t0 = time.perf_counter()
                answer = evaluator(features(request, norm))
                spent += time.perf_counter() - t0
                request = gen.send(answer)
        except StopIteration as stop:
            result = stop.value
    return _with_eval_time(result, spent)


def run_lockstep(coroutines: Sequence[SearchCoroutine], evaluator: Evaluator, map_ctx) -> list[SearchResult]:
    """Advance many searches together, one features + evaluator call per round for all of them.

    Every tree gets exactly the answers it would get alone (the evaluator must be row-wise
    deterministic, i.e. a row's output must not depend on the other rows of its batch).
    ``map_ctx``: the :class:`~.imdp.MapContext` every tree's IMDP was built on.
    """
    with _collector_paused():
        return _run_lockstep(coroutines, evaluator, map_ctx)


def _run_lockstep(coroutines: Sequence[SearchCoroutine], evaluator: Evaluator, map_ctx) -> list[SearchResult]:
    features = map_ctx.features
    norm = normalisation_of(evaluator)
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
        probs, vals = evaluator(features(batch, norm))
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


@contextmanager
def _collector_paused():
    """Pause Python's cyclic garbage collector for one decision.

    A search allocates tens of thousands of small lists and tuples, none in a reference cycle
    (refcounting frees them); each allocation burst would otherwise trigger collections that
    walk every object a long-lived situation cache holds (measured: 25 % of a decision with a
    fleet cache). Restored afterwards, so cycles made elsewhere are still collected.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _with_eval_time(result: SearchResult, seconds: float) -> SearchResult:
    from dataclasses import replace

    return replace(result, seconds_eval=seconds)
