"""Sequence files: schema errors, terrain, and continuity across every junction."""

from pathlib import Path

import numpy as np
import pytest
from reference_checks import gaps, height_at, junction_errors

from locojump.reference.builder import ReferenceConfig, build_reference, build_references
from locojump.reference.sampler import SamplerConfig, sample_sequences
from locojump.reference.sequence import SequenceError, load_sequence, parse_sequence

EXAMPLES = sorted((Path(__file__).parents[1] / "examples" / "sequences").glob("*.yaml"))
CFG = ReferenceConfig()
H = CFG.model.stance_height


def _check_continuity(ref):
    err = junction_errors(ref)
    assert err.size == 0 or err.max() < 1e-6
    # the sampled grid is uniform and consistent: p advances by about v dt everywhere
    assert np.allclose(np.diff(ref.t), ref.dt)
    dp = np.abs(np.diff(ref.pos, axis=0) - 0.5 * (ref.vel[1:] + ref.vel[:-1]) * ref.dt).max()
    assert dp < 1e-4
    assert np.abs(np.diff(ref.vel, axis=0)).max() < 0.05  # no velocity jumps between samples
    assert np.isfinite(ref.pos).all() and np.isfinite(ref.acc).all()


def test_five_examples_exist():
    assert {p.name for p in EXAMPLES} == {"single_pronk.yaml", "single_trot.yaml", "continuous_jumping.yaml",
                                          "trot_jump_transitions.yaml", "parkour.yaml"}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_examples_continuous(path):
    ref = build_reference(path, 0.002, CFG)
    _check_continuity(ref)
    assert ref.segments[0]["t_start"] == 0.0
    assert ref.segments[-1]["t_end"] == pytest.approx(len(ref.t) * 0.002, abs=0.0021)
    jumps = [s for s in ref.segments if s["type"] == "jump"]
    after_trot = [i > 0 and ref.segments[i - 1]["type"] in ("trot", "approach")
                  for i, s in enumerate(ref.segments) if s["type"] == "jump"]
    for s, crouched in zip(jumps, after_trot, strict=True):
        assert s["target"]["gap"] == 0.0 or s["target"]["rear_feet_clear"]   # every foot clears a gap
        # the diagonal pair planted as the stance begins still reaches the ground at lift-off: the COM is
        # no higher than a leg straight at its knee limit allows that far behind the hip (the crouch; a
        # step-up is crouched once from its uncrouched plan, which it does not fully close, see builder)
        tgt, m = s["target"], CFG.model
        if tgt["height"] > 0.0:
            continue
        k0 = int(np.ceil(s["t_start"] / 0.002 - 1e-9))
        k_lo = k0 + int(round(tgt["t_lo"] / 0.002))
        ground = height_at(ref.terrain, ref.pos[k0, 0])[0]
        behind = (ref.pos[k_lo, 0] - ref.pos[k0, 0]) - min(tgt["entry_speed"] * CFG.foot_lead_time, CFG.foot_lead_max)
        lift_off = ref.pos[k_lo, 2] - ground
        # the crouch goes at most jump_crouch_max deep (the parkour gap jump needs all of it); a trot into a
        # level jump crouches by reach_margin more (a step down keeps reach_margin_fallback)
        depth = ground + H - ref.pos[k0, 2]
        assert lift_off <= m.reach_height(behind) + 2.5e-3   # parkour's gap jump: 2.06 mm since its step-up crouches
        if crouched and tgt["height"] == 0.0 and depth < CFG.jump_crouch_max - 1e-3:
            assert lift_off <= m.reach_height(behind) - CFG.reach_margin + 2e-3
    if path.stem == "continuous_jumping":
        assert len(jumps) >= 4
    if path.stem == "parkour":   # the case: a 10 cm step up, then a 30 cm gap
        assert [(s["target"]["height"], s["target"]["gap"]) for s in jumps][:2] == [(0.1, 0.0), (-0.1, 0.3)]


def test_random_sequences_continuous():
    seqs = sample_sequences(20, seed=3)
    for ref in build_references(seqs, 0.002, CFG, batched=True):
        _check_continuity(ref)


def test_trot_gait_starts_inside_the_landing_transition():
    """After a landing, FL+RR lift `trot_lead_in` before the trot starts (not before `landing_settle`),
    and the trot continues that gait: every stance and swing of the pattern keeps its length."""
    seq = {"primitives": [{"type": "jump", "distance": 0.3}, {"type": "trot", "duration": 1.0, "speed": 0.5},
                          {"type": "stand", "duration": 0.3}]}
    cfg = ReferenceConfig()
    ref = build_reference(seq, 0.002, cfg)
    _check_continuity(ref)
    tr = next(s for s in ref.segments if s["type"] == "transition")
    trot_seg = next(s for s in ref.segments if s["type"] == "trot")
    lead = cfg.trot_lead_in
    assert tr["t_end"] - tr["t_start"] > lead + cfg.landing_settle   # so the full lead-in applies
    fl, fr = ref.contact[:, 0], ref.contact[:, 1]
    first_lift = np.flatnonzero((ref.t > tr["t_start"]) & ~fl)[0]
    assert ref.t[first_lift] == pytest.approx(tr["t_end"] - lead, abs=0.0021)
    assert fr[first_lift:np.searchsorted(ref.t, tr["t_end"])].all()  # the other pair carries the body
    # inside the trot (and across its start) the swings and stances have the gait's lengths
    sel = (ref.t >= tr["t_start"] + cfg.landing_settle) & (ref.t < trot_seg["t_end"])
    for leg in (fl, fr):
        runs = np.diff(np.flatnonzero(np.diff(leg[sel].astype(int)) != 0)) * 0.002
        swing, stance = (1 - cfg.trot.duty) * cfg.trot.period, cfg.trot.duty * cfg.trot.period
        assert np.all(np.isclose(runs, swing, atol=0.0041) | np.isclose(runs, stance, atol=0.0041))
    # with the lead-in off, the gait starts at the trot: four feet down through the whole transition
    off = build_reference(seq, 0.002, ReferenceConfig(trot_lead_in=None))
    tr_off = next(s for s in off.segments if s["type"] == "transition")
    in_tr = (off.t >= tr_off["t_start"]) & (off.t < tr_off["t_end"] - 0.001)
    assert off.contact[in_tr].all()


def test_unoptimised_mode_keeps_landing_discontinuity():
    opt = build_reference(EXAMPLES[[p.stem for p in EXAMPLES].index("single_pronk")], 0.002, CFG)
    raw = build_reference(EXAMPLES[[p.stem for p in EXAMPLES].index("single_pronk")], 0.002,
                          ReferenceConfig(optimize_transitions=False))
    assert "transition" not in [s["type"] for s in raw.segments[2:]]
    assert junction_errors(raw)[:, 1].max() > 0.5   # the landing velocity is dropped
    assert junction_errors(opt).max() < 1e-6


def test_terrain_step_and_gap():
    ref = build_reference({"primitives": [{"type": "trot", "duration": 2.0, "speed": 0.8},
                                          {"type": "jump", "distance": 0.6, "height": 0.1},
                                          {"type": "trot", "duration": 2.0, "speed": 0.8},
                                          {"type": "jump", "distance": 0.6, "gap": 0.3},
                                          {"type": "trot", "duration": 1.0, "speed": 0.8}]}, 0.002, CFG)
    ter = ref.terrain
    jumps = [s for s in ref.segments if s["type"] == "jump"]
    j1, j2 = jumps
    x1 = ref.pos[int(j1["t_start"] / 0.002), 0]
    assert height_at(ter, x1)[0] == 0.0 and height_at(ter, x1 + 0.6)[0] == pytest.approx(0.1)
    assert height_at(ter, ref.pos[-1, 0])[0] == pytest.approx(0.1)   # heights persist
    # the step edge lies midway in the span no foot needs: past the front feet in the stance and short
    # of the rear feet at touchdown, each ahead of its nominal offset by the Raibert lead at its speed
    m, v = CFG.model, j1["target"]["entry_speed"]
    front, rear = j1["target"]["foot_free_span"]
    edge = ter.blocks[0, 1]
    assert edge == pytest.approx(0.5 * (front + rear)) and front < edge < rear
    lead = min(v * CFG.foot_lead_time, CFG.foot_lead_max)
    assert front - (x1 + m.foot_x_front + lead) >= m.foot_radius + CFG.edge_margin - 1e-9
    x_td, v_td = j1["target"]["p_d"][0], j1["target"]["v_td"][0]
    lead_td = min(v_td * CFG.foot_lead_time, CFG.foot_lead_max)
    assert (x_td + m.foot_x_rear + lead_td) - rear == pytest.approx(m.foot_radius + CFG.edge_margin
                                                                     + CFG.touchdown_margin)
    (g0, g1), = gaps(ter)
    assert g1 - g0 == pytest.approx(0.3)
    x2 = ref.pos[int(np.ceil(j2["t_start"] / 0.002)), 0]
    assert x2 < g0 and g1 < x2 + 0.6 + 1e-9
    assert np.isnan(height_at(ter, 0.5 * (g0 + g1))[0])
    # touchdown and the trots after are at stance height over the new ground
    assert ref.pos[-1, 2] == pytest.approx(0.1 + H)
    # the flight path stays above the ground it crosses
    flight = ~ref.contact.any(1)
    assert (ref.pos[flight, 2] > 0.1 + 0.1).all()


def _err(text):
    import yaml
    with pytest.raises(SequenceError) as e:
        parse_sequence(yaml.safe_load(text), text)
    return str(e.value)


def test_schema_errors_name_entry_and_line():
    m = _err("primitives:\n  - {type: stand, duration: 0.5}\n  - {type: backflip, duration: 1}\n")
    assert "primitives[1]" in m and "line 3" in m and "backflip" in m and "jump" in m
    m = _err("primitives:\n  - {type: trot, duration: 1.0}\n")
    assert "primitives[0]" in m and "'speed'" in m and "missing" in m
    m = _err("primitives:\n  - {type: stand, duration: 0.5}\n  - {type: stand, duration: -1}\n")
    assert "primitives[1]" in m and "duration" in m and "(0, 600]" in m
    m = _err("primitives:\n  - {type: jump, distance: 0.4, repeat: 1.5}\n")
    assert "repeat" in m and "integer" in m
    m = _err("primitives: []\n")
    assert "non-empty" in m
    m = _err("start: {speed: -1}\nprimitives:\n  - {type: stand, duration: 1}\n")
    assert "start.speed" in m


def test_build_errors_name_entry(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("primitives:\n  - {type: stand, duration: 0.5}\n"
                 "  - {type: jump, distance: 0.4, height: 0.5}\n")
    with pytest.raises(SequenceError, match=r"primitives\[1\] \(jump, line 3\).*height"):
        build_reference(load_sequence(f), 0.002, CFG)
    f.write_text("primitives:\n  - {type: jump, distance: 0.3, gap: 0.3}\n")
    with pytest.raises(SequenceError, match=r"primitives\[0\].*gap"):
        build_reference(f, 0.002, CFG)


def test_brief_schema_example(tmp_path):
    f = tmp_path / "brief.yaml"
    f.write_text("""start: {speed: 0.0}
primitives:
  - {type: stand, duration: 0.5}
  - {type: trot, duration: 2.0, speed: 1.0}
  - {type: jump, distance: 0.6, height: 0.10}
  - {type: jump, distance: 0.5, gap: 0.3}
  - {type: jump, distance: 0.4, repeat: 3}
  - {type: trot, duration: 1.5, speed: 0.8}
""")
    ref = build_reference(f, 0.002, CFG)
    _check_continuity(ref)
    assert [s["type"] for s in ref.segments].count("jump") == 5
    assert ref.rpy.shape == ref.omega.shape == ref.pos.shape and not ref.rpy.any()
    assert ref.segment.max() == len(ref.segments) - 1


def test_sampler_deterministic():
    a = sample_sequences(5, seed=11, cfg=SamplerConfig())
    b = sample_sequences(5, seed=11, cfg=SamplerConfig())
    c = sample_sequences(5, seed=12, cfg=SamplerConfig())
    assert a == b and a != c
    for s in a:
        parse_sequence(s)


def test_sampler_rest_stands_frame_each_sequence():
    """`rest_duration` puts a stand before the first primitive and after the last (the examples' shape),
    drawn after the primitives, so a sequence's primitives are those drawn without it; the default draws
    no rests, so the held-out sets of earlier sessions are unchanged."""
    from locojump.reference.sampler import draw_sequence

    rested = SamplerConfig(rest_duration=(0.3, 1.0))
    plain = draw_sequence(np.random.default_rng(5), SamplerConfig())
    framed = draw_sequence(np.random.default_rng(5), rested)
    first, *middle, last = framed["primitives"]
    assert middle == plain["primitives"]
    for stand in (first, last):
        assert stand["type"] == "stand" and 0.3 <= stand["duration"] <= 1.0
    for s in sample_sequences(4, seed=11, cfg=rested):
        parse_sequence(s)
        assert s["primitives"][0]["type"] == s["primitives"][-1]["type"] == "stand"
    assert sample_sequences(3, seed=11, cfg=SamplerConfig(rest_duration=(0.0, 0.0))) == \
        sample_sequences(3, seed=11, cfg=SamplerConfig())
    for bad in ((0.0, 0.5), (-1.0, -0.5), (0.5, 700.0)):
        with pytest.raises(ValueError, match="rest_duration"):
            SamplerConfig(rest_duration=bad)


def test_sampled_gaps_are_cleared_by_every_foot():
    """With `gaps_clear_every_foot` (default) no sampled gap lies where a rear foot lands; without it the
    same ranges do produce such gaps, so the filter is what keeps them out."""
    from locojump.reference.builder import check_sequence

    ranges = dict(p_height=0.0, p_gap=1.0, jump_distance=(0.4, 0.8), jump_gap=(0.1, 0.3),
                  type_weights=(0.0, 0.5, 0.5))

    def gap_jumps(seqs):
        return [j for s in seqs for j in check_sequence(s, CFG) if j["gap"] > 0.0]

    kept = gap_jumps(sample_sequences(12, seed=3, cfg=SamplerConfig(**ranges)))
    assert kept and all(j["rear_feet_clear"] for j in kept)
    unfiltered = gap_jumps(sample_sequences(12, seed=3, cfg=SamplerConfig(**ranges, gaps_clear_every_foot=False)))
    assert any(not j["rear_feet_clear"] for j in unfiltered)


def test_sampled_terrain_fits_the_scenes_boxes():
    """Each step or gap starts a terrain block, and the env's scene has NUM_TERRAIN_BOXES boxes (a sampler
    with up to 5 repeats drew sequences of 9 blocks, which the env refused): `max_terrain_blocks`, by default
    the scene's count, redraws a sequence that needs more. Shown with a limit of 3 on draws that exceed it."""
    from locojump.assets.go2 import NUM_TERRAIN_BOXES
    from locojump.reference.builder import checked_plan

    def blocks(seqs):
        return [len(checked_plan(s, CFG).terrain.blocks) for s in seqs]

    assert SamplerConfig().max_terrain_blocks == NUM_TERRAIN_BOXES
    assert max(blocks(sample_sequences(6, seed=4, cfg=SamplerConfig(max_terrain_blocks=100), ref_cfg=CFG))) > 3
    assert max(blocks(sample_sequences(6, seed=4, cfg=SamplerConfig(max_terrain_blocks=3), ref_cfg=CFG))) <= 3


def test_a_jump_after_a_trot_is_entered_at_the_capped_speed_and_restepped():
    """A 0.6 m step-up would need 1.39 m/s with no stance acceleration; the trot runs into it at
    `jump_entry_speed_max` and the stance's constant forward acceleration (within the friction share)
    makes up the rest, landing on target. The diagonal pair that stood longest steps again at the jump's
    start, and the step edge leaves room for that foot."""
    seq = {"primitives": [{"type": "trot", "duration": 2.0, "speed": 0.8},
                          {"type": "jump", "distance": 0.6, "height": 0.1},
                          {"type": "trot", "duration": 2.0, "speed": 0.8}]}
    ref = build_reference(seq, 0.002, CFG)
    _check_continuity(ref)
    j = next(s for s in ref.segments if s["type"] == "jump")
    tgt = j["target"]
    k0 = int(np.ceil(j["t_start"] / 0.002 - 1e-9))
    natural = 0.6 / (tgt["t_lo"] + tgt["t_fl"])
    assert natural > CFG.jump_entry_speed_max + 0.2
    m = CFG.model
    t_lo, t_fl = tgt["t_lo"], tgt["t_fl"]
    a_ground_min = ref.acc[k0:k0 + int(t_lo / 0.002), 2].min() + m.gravity
    a_friction = CFG.jump_friction_use * m.mu * a_ground_min
    # the cap, or the lowest speed from which friction still makes up the distance (x = v0 c0 + a c1)
    lowest = (0.6 - a_friction * t_lo * (0.5 * t_lo + t_fl)) / (t_lo + t_fl)
    assert tgt["entry_speed"] == pytest.approx(max(CFG.jump_entry_speed_max, lowest), rel=1e-3)
    assert ref.vel[k0, 0] == pytest.approx(tgt["entry_speed"], abs=1e-3)
    a_x = tgt["a_xy"][0]
    assert 0.0 < a_x <= a_friction + 1e-3
    assert np.allclose(ref.acc[k0:k0 + 100, 0], a_x)
    assert tgt["p_d"][0] - ref.pos[k0, 0] == pytest.approx(0.6, abs=1e-6)
    # it touches down at stance height over the step, which the gentle default eq. (4) ramp reaches
    assert tgt["p_d"][2] == pytest.approx(0.1 + m.stance_height) and t_lo == CFG.pronk.stance_time
    lift_off = ref.pos[k0 + int(round(t_lo / 0.002)), 2]
    assert lift_off < tgt["p_d"][2] < lift_off + 0.1
    # the restepped pair is the one that landed earlier in the trot: it was down just before the other landed
    legs = np.array(tgt["restep_legs"])
    assert legs.sum() == 2 and (legs == [False, True, True, False]).all() or (legs == [True, False, False, True]).all()
    before = ref.contact[k0 - 30]
    assert before[legs].all() and not before[~legs].any()
    n = int(round(CFG.jump_restep_time / 0.002))
    assert not ref.contact[k0:k0 + n][:, legs].any() and ref.contact[k0:k0 + n][:, ~legs].all()
    assert ref.contact[k0 + n + 1].all()
    # the edge lies past the restepped front foot at its landing (Raibert lead over the rest of the stance)
    edge = ref.terrain.blocks[0, 1]
    t_s = CFG.jump_restep_time
    v_s = ref.vel[k0 + n, 0]
    lead = min(v_s * min(0.5 * (tgt["t_lo"] - t_s), CFG.foot_lead_time), CFG.foot_lead_max)
    assert edge - (ref.pos[k0 + n, 0] + m.foot_x_front + lead) >= m.foot_radius + CFG.edge_margin - 1e-4
    # without the cap the jump is entered at its natural speed; without the restep all four feet stay down
    free = build_reference(seq, 0.002, ReferenceConfig(jump_entry_speed_max=None, jump_restep_time=None,
                                                       step_up_touchdown_at_stance=False))
    jf = next(s for s in free.segments if s["type"] == "jump")
    kf_lo = int(np.ceil(jf["t_start"] / 0.002 - 1e-9)) + int(round(jf["target"]["t_lo"] / 0.002))
    assert jf["target"]["p_d"][2] == pytest.approx(free.pos[kf_lo, 2] + 0.1, abs=0.01)   # legs extended
    natural_free = 0.6 / (jf["target"]["t_lo"] + jf["target"]["t_fl"])
    assert jf["target"]["entry_speed"] == pytest.approx(natural_free, rel=1e-3) and abs(jf["target"]["a_xy"][0]) < 1e-9
    kf = int(np.ceil(jf["t_start"] / 0.002 - 1e-9))
    assert free.contact[kf:kf + int(jf["target"]["t_lo"] / 0.002)].all()
    # a slow jump (0.25 m from a 0.5 m/s trot: lag + travel 0.22 m < jump_restep_span) keeps its feet down
    slow = build_reference({"primitives": [{"type": "trot", "duration": 2.0, "speed": 0.5},
                                           {"type": "jump", "distance": 0.25},
                                           {"type": "trot", "duration": 1.0, "speed": 0.5}]}, 0.002, CFG)
    js = next(s for s in slow.segments if s["type"] == "jump")
    assert not any(js["target"]["restep_legs"]) and js["target"]["restep_time"] == 0.0


def test_a_gap_lies_where_no_foot_stands():
    """A gap that fits between the front feet's last stance and the rear feet's touchdown is centred there
    (`rear_feet_clear`); a narrower foot-free span keeps the schema's meaning (under the flight, from the
    front feet) and says that the rear feet land in it."""
    def gap_jump(d):
        ref = build_reference({"primitives": [{"type": "trot", "duration": 2.0, "speed": 0.8},
                                              {"type": "jump", "distance": d, "gap": 0.3},
                                              {"type": "trot", "duration": 1.5, "speed": 0.8}]}, 0.002, CFG)
        return ref, next(s for s in ref.segments if s["type"] == "jump")["target"]

    ref, tgt = gap_jump(0.95)
    (g0, g1), = gaps(ref.terrain)
    front, rear = tgt["foot_free_span"]
    assert tgt["rear_feet_clear"] and front <= g0 and g1 <= rear
    assert g0 - front == pytest.approx(rear - g1)
    assert g1 - g0 == pytest.approx(0.3)
    ref, tgt = gap_jump(0.6)
    (g0, g1), = gaps(ref.terrain)
    assert not tgt["rear_feet_clear"] and g1 < tgt["p_d"][0]


def test_a_short_chained_jump_resteps_inside_the_landing_transition():
    """Two chained 0.3 m jumps: the planted feet would carry the COM ~0.29 m (transition + stance), above
    `chain_restep_span`, so one diagonal pair swings inside the landing transition; with the chained span at
    the jump re-step's as it was then (the old rule: None and 0.3) all four feet stay down."""
    seq = {"primitives": [{"type": "trot", "duration": 1.0, "speed": 0.8}, {"type": "jump", "distance": 0.3},
                          {"type": "jump", "distance": 0.3}, {"type": "stand", "duration": 0.3}]}

    def chained_transition_swings(cfg: ReferenceConfig) -> np.ndarray:
        ref = build_reference(seq, 0.002, cfg)
        _check_continuity(ref)
        kinds = [s["type"] for s in ref.segments]
        i = next(k for k in range(1, len(kinds) - 1) if kinds[k - 1:k + 2] == ["jump", "transition", "jump"])
        tr = ref.segments[i]
        inside = (ref.t >= tr["t_start"]) & (ref.t < tr["t_end"] - 0.001)
        return (~ref.contact[inside]).any(0)

    assert CFG.chain_restep_span < 0.29
    assert chained_transition_swings(CFG).tolist() == [True, False, False, True]   # one diagonal pair re-steps
    assert not chained_transition_swings(ReferenceConfig(chain_restep_span=None, jump_restep_span=0.3)).any()


def test_a_chained_step_up_without_room_resteps_both_pairs_inside_the_landing_transition():
    """A chained step-up whose jump-start re-step would put the front foot past the step's edge (held-out
    seed 1000003, sequence 22): both diagonal pairs re-step in the landing transition, one after the other
    and never together, all four feet are down at the jump's start and the jump itself re-steps no leg.
    The terrain and the COM reference are those of the old rule, under which no foot swings there."""
    from dataclasses import replace

    seq = {"primitives": [{"type": "trot", "duration": 1.8195, "speed": 0.7008}, {"type": "jump", "distance": 0.3275},
                          {"type": "jump", "distance": 0.5427, "height": 0.0694, "repeat": 2},
                          {"type": "stand", "duration": 0.3}]}

    def first_chained(ref) -> tuple[np.ndarray, dict]:
        kinds = [s["type"] for s in ref.segments]
        i = next(k for k in range(1, len(kinds) - 1) if kinds[k - 1:k + 2] == ["jump", "transition", "jump"])
        tr = ref.segments[i]
        inside = (ref.t >= tr["t_start"]) & (ref.t < tr["t_end"] - 1e-9)
        return ~ref.contact[inside], ref.segments[i + 1]["target"]

    ref = build_reference(seq, 0.002, CFG)
    _check_continuity(ref)
    off, jump = first_chained(ref)
    assert jump["height"] > 0.0 and not any(jump["restep_legs"])
    # its first jump (0.33 m from 0.7 m/s: 0.29 m over the trailing pair, above jump_restep_span) re-steps
    assert any(next(s for s in ref.segments if s["type"] == "jump")["target"]["restep_legs"])
    first, then = off[:, 0], off[:, 1]                    # FL (with RR) swings first, then FR (with RL)
    assert np.array_equal(off[:, 0], off[:, 3]) and np.array_equal(off[:, 1], off[:, 2])
    assert first.any() and then.any() and not (first & then).any()
    assert np.nonzero(first)[0].max() < np.nonzero(then)[0].min()
    for legs in (first, then):                            # one swing each, of at least chain_restep_min
        assert np.count_nonzero(np.diff(legs.astype(int)) == 1) == 1
        assert np.count_nonzero(legs) * ref.dt >= CFG.chain_restep_min - 1e-9
    assert not off[-int(round(CFG.chain_restep_margin / ref.dt)):].any()

    old = build_reference(seq, 0.002, replace(CFG, chain_restep_both=False))
    assert not first_chained(old)[0].any()
    assert np.array_equal(old.terrain.blocks, ref.terrain.blocks) and np.array_equal(old.pos, ref.pos)


def test_deeper_crouch_falls_back_where_a_step_up_goes_out_of_reach():
    """`reach_margin` crouches deeper before a jump; a step-up it puts out of reach is planned with
    `reach_margin_fallback` instead (a validation sampled sequence, seed 1000005), as it was built before,
    and what that margin refuses stays refused."""
    from dataclasses import replace

    from locojump.reference.builder import check_sequence

    seq = {"primitives": [{"type": "trot", "duration": 2.4089, "speed": 0.7888},
                          {"type": "trot", "duration": 2.2623, "speed": 1.1306},
                          {"type": "jump", "distance": 0.5461, "height": 0.0118, "repeat": 2}]}
    assert CFG.reach_margin > 0.0 and CFG.reach_margin_fallback == 0.0
    before = replace(CFG, reach_margin=0.0, reach_margin_fallback=None, chain_crouch=False)
    with pytest.raises(SequenceError):
        check_sequence(parse_sequence(seq), replace(before, reach_margin=CFG.reach_margin))
    old = check_sequence(parse_sequence(seq), before)
    assert check_sequence(parse_sequence(seq), CFG) == old
    # and one that only the deeper crouch builds (held-out seed 1000003) stays refused: the same sets build
    refused = {"primitives": [{"type": "trot", "duration": 1.6287, "speed": 0.3071},
                              {"type": "jump", "distance": 0.5486, "height": 0.0385, "repeat": 3}]}
    check_sequence(parse_sequence(refused), replace(before, reach_margin=CFG.reach_margin))
    for cfg in (CFG, before):
        with pytest.raises(SequenceError):
            check_sequence(parse_sequence(refused), cfg)


# --------------------------------------------------------------------------------------------------
# bad input: every mistake is one SequenceError line in the file's terms (index, type, line, field, range)
# --------------------------------------------------------------------------------------------------
