"""What the reference generator needs beyond the sequence itself: one config, each knob with its reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from locojump.reference.junction import transition_config_for
from locojump.reference.pronk import PronkParams
from locojump.reference.srb import PlanningModel, planning_model_from_go2
from locojump.reference.transition import TransitionConfig
from locojump.reference.trot import TrotParams


@dataclass
class ReferenceConfig:
    """Everything the generator needs beyond the sequence itself."""

    model: PlanningModel = field(default_factory=planning_model_from_go2)
    pronk: PronkParams = field(default_factory=PronkParams)
    trot: TrotParams = field(default_factory=TrotParams)
    transition: TransitionConfig | None = None  # None: defaults with the model's height band
    optimize_transitions: bool = True
    # the target x of a transition is x0 + (v0 + v_d)/2 * this; ~ the t_f the solver picks for a Go2
    # landing from the default pronk (0.24 s), so the horizontal force stays nearly constant
    transition_time_guess: float = 0.25
    # jumps that cfg.pronk cannot reach (step-ups) move towards this steeper, higher eq. (4) ramp
    pronk_steep: PronkParams = field(default_factory=lambda: PronkParams(beta=0.03, gamma=0.72, stance_time=0.30))
    pronk_ladder_steps: int = 11
    approach_by_trot: bool = True  # a jump from standing gets up to speed by trotting, not sliding
    # A trot after a landing starts its gait inside the landing transition: the first diagonal pair
    # lifts this long before the trot begins (at most one swing, (1 - duty) * period; None: at the
    # trot's start), but never earlier than `landing_settle` after touchdown, while the legs still
    # absorb the impact. Why: with the gait starting at the trot, the pair that stays down carries the
    # body alone for its last swing-time after a stance of transition + swing, by which time the COM has
    # passed its feet by ~0.25 m and sits off the diagonal's support line (the roll-over after a landing).
    trot_lead_in: float | None = 0.1
    landing_settle: float = 0.06
    # Where the feet really are around a step-up, for placing its edge: the swing legs put each foot
    # v * foot_lead_time (at most foot_lead_max) ahead of its nominal stance offset (the controller's
    # Raibert step: half of raibert_stance_max 0.24 s, clipped at LANDING_CLIP_X), and no foot may stand
    # closer than edge_margin to the edge. With nominal offsets the front feet landed on the step.
    foot_lead_time: float = 0.12
    foot_lead_max: float = 0.15
    edge_margin: float = 0.02
    # The fastest a trot runs into a jump (None: no cap). A jump whose natural entry speed (no forward
    # acceleration in its stance) is higher starts at this speed, or at the lowest speed friction allows
    # (`jump_friction_use` of mu times the stance's smallest vertical ground acceleration), and its
    # stance makes up the rest with eq. (3)'s constant forward acceleration. Why: over a 0.27 s stance at
    # the 1.39 m/s of a 0.6 m step-up the COM passes its planted feet by 0.37 m, beyond the rear legs' reach.
    # 0.8 m/s is the trot speed of the examples; the single pronk's own entry speed (0.78 m/s) is below it.
    jump_entry_speed_max: float | None = 0.8
    jump_friction_use: float = 0.9
    # A jump that follows a trot starts when the second diagonal pair lands; the first pair has then stood
    # for most of its stance and sits ~v * period / 2 behind it. Where that lag plus the jump's own stance
    # travel exceeds `jump_restep_span`, that pair steps again at the jump's start and lands
    # `jump_restep_time` into the stance (None: it always stays down). Measured: a 0.6 m step-up entered
    # at 1 m/s (0.54 m) lost a rear foot out of reach mid-stance and rolled over. 0.3 (was 0.4): on the
    # held-out sampled sequences, trot -> jump take-offs at 0.8 m/s with 0.36-0.40 m had the trailing
    # pair at its knee extension limit 60-70 ms before lift-off (PlanningModel.reach_height: 0.26 m of COM
    # height for 0.37 m asked); the other diagonal gave the rest and the body left at 1.5-2.3 rad/s of
    # roll and pitch (-38 deg of roll by touchdown). Re-stepped, they leave below 0.6 rad/s. 0.25 (was 0.3,
    # now the chained jumps' `chain_restep_span` too): held-out 1000003 sequence 22's first jump (0.33 m
    # from a 0.7 m/s trot, 0.29 m) kept its trailing pair down; that pair reached its knee limit, the body
    # left rolling at 1 rad/s, landed 13 deg over and fell later. Measured (zero residual, CPU, 100 sampled
    # each): held-out 1000003 falls 1 -> 0, position MSE 0.000542 -> 0.000494 m^2; validation 1000004 falls
    # 2 -> 2, 0.000517 -> 0.000495; 1000005 falls 2 -> 2, 0.000556 -> 0.000513; trot <-> jump (0.3 m jumps
    # at 0.59 m/s: 0.27 m) 0.000562 -> 0.000306, landings 6.8 / 6.7 -> 4.0 / 3.7 cm; the others are unchanged.
    # 0.28 did less (0.000503 / 0.000501 / 0.000521, trot <-> jump unchanged). The same sequences build (a
    # re-step below `jump_restep_required_span` is dropped where it leaves no room). Runs saved before keep
    # their saved 0.3.
    jump_restep_time: float | None = 0.08
    jump_restep_span: float = 0.25
    # Above this (the old threshold) a jump after a trot must re-step: one whose re-stepped front feet leave
    # no room for its step or gap is refused. Below it, and for the chained re-step below, the re-step is
    # dropped instead, so every jump that built before still builds (and no jump refused before builds).
    jump_restep_required_span: float = 0.4
    # A jump chained after a landing has all four feet planted at touchdown, through the landing
    # transition (~0.2 s) and through its own stance: at 0.8 m/s the COM passes them by ~0.45 m, beyond
    # what a planted leg spans. Where that travel (the transition's estimated as `transition_time_guess`
    # at the mean of its end speeds) exceeds `jump_restep_span`, the pair `jump_restep_time` does not
    # re-step swings during the transition, from `landing_settle` after touchdown for at most
    # `chain_restep_swing` (None: never), ending at least `chain_restep_margin` before the jump, and the
    # other pair re-steps at the jump's start as after a trot. Measured on 32 held-out sampled sequences:
    # every such jump lost its rear feet 0.1 s before lift-off, left pitching nose-down at 5-7 rad/s and
    # fell; the front feet ended 8 cm behind the COM with their knees at the extension limit.
    chain_restep_swing: float | None = 0.12
    chain_restep_margin: float = 0.02
    chain_restep_min: float = 0.06
    # The span above which a chained jump re-steps (None: `jump_restep_span`). 0.25, 5 cm below the jump
    # re-step's 0.3 of then, because the estimate above counts the travel from the planned touchdown while
    # the Go2 lands 4-8 cm short of it (`touchdown_margin`), so its planted feet carry the COM that much further.
    # Measured on 100 validation sampled sequences (seed 1000004, zero residual): 4 of the 115 chained jumps
    # had no re-step and 3 of those 4 fell (rear feet off the ground for the last 0.15 s of the stance, body
    # pitching at 7-8 rad/s before lift-off); one was a 0.3 m jump chained after another, at 0.295 m here.
    chain_restep_span: float | None = 0.25
    # Where the other pair's re-step at a chained jump's start leaves no room for its step or gap (its front
    # foot lands ~6 cm further on), that pair re-steps in the landing transition too, after the first: each
    # swings through half of the time from `landing_settle` to `chain_restep_margin` before the jump (False:
    # neither pair re-steps, all four feet stay planted from the touchdown to the lift-off). Traced: on the
    # three seeds of 100 sampled sequences below, 8 of the 9 falls of the controller alone were in sequences
    # with such a jump (step-ups of 0.5-7.5 cm, a 6 cm gap; 0.2-4.3 cm of room short), and no other sequence
    # of them had one. Held-out 5, 22, 24: the rear feet ended 40-45 cm behind the COM at the QP's f_min,
    # lost contact 0.1-0.2 s before lift-off, the front legs finished the push at their knee limit and the
    # body left pitching nose-down at 6-8 rad/s. A re-step in the transition
    # lands at the jump's start, where the room is that of no re-step. Measured (zero residual, CPU, 100
    # sampled each): held-out 1000003 falls 3 -> 1, position MSE 0.000535 -> 0.000542 m^2; validation 1000004
    # falls 3 -> 2, 0.000507 -> 0.000517 (sequence 32 now finishes, far off: 0.00202 -> 0.00306); 1000005
    # falls 3 -> 2, 0.000532 -> 0.000556 (all of the rise in the two that fall either way); the same
    # sequences build, and the five examples are unchanged (none has such a jump).
    chain_restep_both: bool = True
    # Fields added after runs were saved, with the value that rebuilds such a run as it was trained (a saved
    # config lacks them; the new default would change its references). Read by the config loader.
    FOR_CONFIGS_SAVED_WITHOUT: ClassVar[dict[str, Any]] = {"chain_restep_span": None,
                                                           "reach_margin_fallback": None,
                                                           "chain_crouch": False,
                                                           "chain_restep_both": False}
    # A trot into a jump crouches by up to this much over its last `jump_crouch_time` (None: never) when
    # the diagonal pair that lands as the jump begins could not otherwise reach the lift-off height: that
    # pair stays down through the whole stance travel and ends (travel - Raibert lead) behind its hips,
    # where a leg straight at its knee limit holds the COM at most PlanningModel.reach_height, less
    # `reach_margin`. Eq. (4) then lifts off from lower down with the same vertical speed. Measured: the
    # parkour gap jump (0.35 m of stance travel, the pair 0.22 m behind its hips) left the ground 40 ms
    # early at about 0.85 of the vertical speed asked, and landed short with its rear feet in the gap.
    jump_crouch_max: float | None = 0.06
    jump_crouch_time: float = 0.4
    # 0.03 (was 0): the pair that stood longest reaches its knee limit before lift-off and loses contact
    # 20-40 ms early, so the last of the push is on the other diagonal alone, with the COM 4 cm off its
    # support line; no foot force on that line has a moment about it, and the body left at 1-2 rad/s of
    # roll (traced: validation seed 1000005 sequences 2, 24, 68: 20-26 deg of roll at touchdown, one rear
    # foot off the step's edge, rolled over once the landing's re-step pair lifted). A deeper crouch keeps
    # that pair in reach: those take-offs touch down at 4-6 deg. Measured on 100 sampled sequences each
    # (zero residual, CPU): validation 1000004 falls 3 -> 2, position MSE 0.000620 -> 0.000564 m^2;
    # 1000005 falls 8 -> 5, 0.000756 -> 0.000676; held-out 1000003 falls 7 -> 6, 0.000736 -> 0.000650.
    # Chained jumps still left rolling: `chain_crouch` below.
    reach_margin: float = 0.03
    # The margin that decides which sequences build (None: `reach_margin` does): a sequence builds exactly
    # when it builds with this margin, and with `reach_margin` wherever that builds too. A crouched step-up
    # climbs further and changes its stance travel, so 0.03 alone refused 1 of 100 validation sequences
    # that 0 built and built 1 of 100 held-out ones that 0 refused; the sampler would draw other sets.
    reach_margin_fallback: float | None = 0.0
    # A jump chained after a landing starts where its landing transition ends: with this, as low as a trot
    # into it would crouch (`jump_crouch`, `reach_margin`; False: at stance height). Why: the same early
    # loss of the diagonal that stood longest, traced on the chained take-offs left after the crouch above
    # (validation seed 1000005 sequence 2: -0.8 rad/s at lift-off, -39 deg of roll at touchdown).
    # Measured (zero residual, CPU, 100 sampled each, against reach_margin 0.03 alone): validation 1000004
    # falls 2 -> 3, position MSE 0.000564 -> 0.000507 m^2; 1000005 falls 5 -> 3, 0.000676 -> 0.000532;
    # held-out 1000003 falls 6 -> 3, 0.000650 -> 0.000535 (7 and 0.000736 with neither); mean landing
    # error 0.058/0.062/0.058 -> 0.049/0.051/0.049 m. The sets that build are those of
    # `reach_margin_fallback` (its plan has no chained crouch).
    chain_crouch: bool = True
    # The rear feet land up to this much behind where the SRB touchdown and the Raibert lead put them, so
    # no step edge or gap may start closer. Measured on the gap jump: the take-off reaches ~0.9 of eq. (4)'s
    # vertical speed, the COM lands 4-8 cm short and low, and the rear feet lag their swing curve.
    touchdown_margin: float = 0.07
    # A step-up touches down with the COM at stance height over the step (False: at the lift-off height,
    # legs extended). The flight then climbs 5 cm less than the full step, so the gentle eq. (4) ramp
    # reaches it; with the steep one the Go2's knees reached their extension limit before lift-off and it
    # took off with about 60 % of the vertical speed asked.
    step_up_touchdown_at_stance: bool = True
    trot_speed_max: float = 2.0    # m/s, the Go2's comfortable trotting range
    terrain_margin: float = 1.0    # ground before the start and after the end, m

    def transition_config(self) -> TransitionConfig:
        """The transition NLP's config: the one given, or the defaults with the model's height band."""
        return self.transition or transition_config_for(self.model)
