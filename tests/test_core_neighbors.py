"""Neighbour search against brute force (property-based), history across rebuilds, slot overflow."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import pairs_within, random_packing, wall_pairs_within

from simshear.engine import Engine
from simshear.state import Particles, Walls

KN, KS = 1.0e6, 6.0e5


def listed_pairs(e):
    h = e.history
    return {(i, int(h.nbr[i, s])) for i in range(e.particles.n) for s in range(h.cnt[i])}


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(2, 60),
    seed=st.integers(0, 10_000),
    skin_frac=st.floats(0.05, 1.0),
    slots=st.integers(1, 16),
)
def test_lists_equal_brute_force_and_survive_rebuilds(n, seed, skin_frac, slots):
    rng = np.random.default_rng(seed)
    side = 0.003 * np.sqrt(n) * 2.2
    pos = rng.random((n, 2)) * side
    rad = 0.003 * (0.5 + rng.random(n))
    walls = Walls.from_segments([[0.0, 0.0], [side, 0.0]], [[side, 0.0], [side, side]])
    p = Particles.from_disks(pos, rad, 2700.0, vel=rng.normal(0, 0.5, (n, 2)))
    skin = skin_frac * rad.min()
    e = Engine(p, walls, kn_pp=KN, ks_pp=KS, mu_pp=0.3, skin=skin, slots=slots, overlap_limit=10.0)
    q = e.particles
    # exactly the pairs within r_i + r_j + skin (slots grown as needed, nothing dropped)
    assert listed_pairs(e) == pairs_within(q.pos, q.radius, skin)
    h = e.history
    cands = {(int(h.wc_p[c]), int(h.wc_w[c])) for c in range(int(h.wc_n[0]))}
    assert cands == wall_pairs_within(q.pos, q.radius, walls.p0, walls.p1, skin)
    for _ in range(3):
        e.run(40)  # moves ~ several skins: rebuilds triggered by the displacement criterion
        c = e.contacts()
        pp = {(int(i), int(j)) for i, j in zip(c.i, c.j, strict=True) if j >= 0}
        pw = {(int(i), int(-j - 1)) for i, j in zip(c.i, c.j, strict=True) if j < 0}
        assert pp == pairs_within(q.pos, q.radius, 0.0)
        assert pw == wall_pairs_within(q.pos, q.radius, e.walls.p0, e.walls.p1, 0.0)


def test_history_carried_over_a_rebuild():
    pos, rad, (p0, p1) = random_packing(80, seed=4, overlap=0.04, box=True)
    rng = np.random.default_rng(4)
    p = Particles.from_disks(pos, rad, 2700.0, vel=rng.normal(0, 0.05, (80, 2)))
    e = Engine(p, Walls.from_segments(p0, p1), kn_pp=1e8, ks_pp=6e7, mu_pp=0.5)
    e.run(20)
    before = e.contacts()
    nb = e.n_rebuilds
    e.request_rebuild()  # force a rebuild now: the springs must follow their partners
    after = e.contacts()
    assert e.n_rebuilds == nb + 1

    def key(c):
        return {(int(i), int(j)): (fn, ft) for i, j, fn, ft in zip(c.i, c.j, c.fn, c.ft, strict=True)}

    kb, ka = key(before), key(after)
    assert kb.keys() == ka.keys()
    assert sum(1 for v in kb.values() if v[1] != 0.0) > 50
    assert all(kb[k] == ka[k] for k in kb)


def test_slot_overflow_grows_and_gives_identical_results():
    pos, rad, (p0, p1) = random_packing(100, seed=6, overlap=-0.1, box=True)
    p = Particles.from_disks(pos, rad, 2700.0, vel=np.random.default_rng(6).normal(0, 0.3, (100, 2)))

    def mk(slots):
        return Engine(p, Walls.from_segments(p0, p1), kn_pp=1e8, ks_pp=6e7, mu_pp=0.5, slots=slots)

    a, b = mk(16), mk(1)
    assert b.history.slots > 1
    a.run(300)
    b.run(300)
    assert a.n_rebuilds > 2
    assert np.array_equal(a.particles.pos, b.particles.pos)
