"""The friction estimator's configuration and outputs (no rclpy).

:class:`FrictionConfig` is ``friction_estimator``'s parameter schema (each field's unit, range and
description: :func:`needle_common.params.param`) with the accepted option values (:data:`MODELS`,
:data:`CONTACT_MODES`, ...) and the papers' options (:data:`PAPER_OPTIONS`);
:class:`FrictionOutput` is one sample's estimate, :class:`FrictionRun` a whole run's. The models
are in :mod:`.friction` and described in ``docs/models.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import NamedTuple, Self

from needle_common.arrays import BoolArray, FloatArray
from needle_common.params import ConfigError, ParameterConfig, check_range, param

from .friction_kernels import MIN_CONTACT_LENGTH, normal_load_iii_a, normal_load_iii_b

__all__ = [
    'BRISTLE_DRIVES',
    'CONTACT_MODES',
    'DAMPING_RATES',
    'DEADBAND_SLOT',
    'MIN_ENCODER_STEP',
    'MODELS',
    'PAPER_OPTIONS',
    'ROTATION_JOINT',
    'TISSUE_ENGAGEMENTS',
    'TISSUES',
    'TISSUE_SEARCHES',
    'VELOCITY_SOURCES',
    'FrictionConfig',
    'FrictionOutput',
    'FrictionRun',
    'old_tissue_form',
    'plateau_intensity',
]


#: Accepted values of the ``model`` parameter, in kernel code order.
MODELS = ('I', 'II', 'III-A', 'III-B', 'karnopp')
CONTACT_MODES = ('fixed', 'tracked', 'detected')
#: 'auto': 'fast' with displacement-driven bristles, 'slow' (001) with velocity-driven ones.
VELOCITY_SOURCES = ('auto', 'slow', 'fast')
#: What the tissue is (the ``tissue`` parameter): not known (the tissue bank learns it), rigid
#: (it does not move), or a massless Kelvin-Voigt body dragged by the friction.
TISSUES = ('unknown', 'rigid', 'kelvin_voigt')
#: What drives the bristle state: the velocity estimate (the papers) or the encoder displacement;
#: 'auto': the displacement once the tissue is known (``tissue`` rigid or kelvin_voigt), else
#: the papers' velocity (:attr:`FrictionConfig.fallback`).
BRISTLE_DRIVES = ('auto', 'velocity', 'displacement')
#: Where the bristle damping's dz/dt comes from (displacement drive).
DAMPING_RATES = ('velocity', 'step')
#: How much of the tissue body the friction drags: the part along the contact, or all of it.
TISSUE_ENGAGEMENTS = ('contact', 'whole')
#: The tissue bank's hypotheses beside the papers' model (:attr:`FrictionConfig.tissue_search`)
TISSUE_SEARCHES = ('grid', 'rigid', 'none')
#: The papers' estimator (001, 002): the bristle state integrates 001's slow-observer velocity,
#: no encoder velocity, no tissue state. Merged over a config it gives the published model; the
#: ``paper_*.yaml`` presets carry the same keys.
PAPER_OPTIONS: dict[str, object] = {'bristle_drive': 'velocity', 'velocity_source': 'slow',
                                    'velocity_filter': 0.0, 'displacement_deadband': 0.0}
#: A position step at most this small [m] is no encoder step (float rounding of a count).
MIN_ENCODER_STEP = 1e-12
#: Index of the deadband in the displacement kernel's parameter vector (friction_kernels).
DEADBAND_SLOT = 14
#: The joint whose encoder gives a spinning needle's rotation (ros-contract.md, joint states).
ROTATION_JOINT = 'needle_rotation'


def plateau_intensity(model: str, reference_length: float, ramp_width: float) -> float:
    """Plateau intensity f [1/m] such that ``F_n(reference_length) = 1``.

    Args:
        model: One of :data:`MODELS`; models other than III-A/III-B have F_n = 1 and give 1.0.
        reference_length: Identification contact length L_id [m] (> 0).
        ramp_width: w [m] (> 0).

    Returns:
        f [1/m] (1.0 for models with a constant load).

    """
    if model == 'III-A':
        return 1.0 / normal_load_iii_a(reference_length, ramp_width, 1.0)
    if model == 'III-B':
        return 1.0 / normal_load_iii_b(reference_length, ramp_width, 1.0)
    return 1.0


@dataclass(frozen=True)
class FrictionConfig(ParameterConfig):
    """Parameters of the friction estimator node (``friction_estimator``).

    Defaults: Model III-B, 002 Table 4 case 1 (needle A, tissue A), lambda = 5, w = 2.5 mm,
    identification through a 76 mm phantom. The paper does not tabulate its Karnopp fit; the
    default ``C = mu_c``, ``B = sigma2`` is the sliding asymptote of the same curve. Each
    field's unit, range and description are its :func:`~.params.param` schema entry
    (``FrictionConfig.schema()``; tabulated in ``docs/parameters.md``).
    """

    model: str = param('III-B', '', 'Friction model.', choices=MODELS)
    sigma0: float = param(1203.0, 'N/m', 'Bristle stiffness sigma0.', low=0.0, low_open=True)
    sigma1: float = param(374.0, 'N s/m', 'Bristle damping sigma1.', low=0.0)
    sigma2: float = param(14.0, 'N s/m', 'Viscous coefficient sigma2.', low=0.0)
    mu_s: float = param(0.788, 'N', 'Normalised static friction (>= mu_c).', low=0.0)
    mu_c: float = param(0.033, 'N', 'Normalised Coulomb friction.', low=0.0, low_open=True,
                        reason='g(v) >= mu_c divides sigma0 |v|')
    alpha: float = param(88.0, 's/m', 'Stribeck decay.', low=0.0)
    shape_exponent: float = param(5.0, '-', 'lambda of the load profile psi = zeta^lambda.',
                                  low=0.0, low_open=True, name='lambda')
    ramp_width: float = param(0.0025, 'm', 'Ramp width w of the load profile.',
                              low=0.0, low_open=True)
    reference_length: float = param(0.076, 'm', 'L_id: contact length at which F_n = 1 '
                                    '(III-A, III-B).', low=0.0, low_open=True)
    karnopp_coulomb: float = param(0.033, 'N', 'Coulomb level C of the Karnopp model.', low=0.0)
    # any sign: a least-squares fit over a strong Stribeck drop can give B < 0 (002)
    karnopp_viscous: float = param(14.0, 'N s/m', 'Viscous slope B of the Karnopp model '
                                   '(any sign).')
    contact_mode: str = param('fixed', '', "'fixed' (contact_length), 'tracked' (from the "
                              "position and entry_position) or 'detected' (entry from the first "
                              'puncture the cutting estimator reports).', choices=CONTACT_MODES)
    contact_length: float = param(0.076, 'm', "Contact length in 'fixed' mode "
                                  "(> 1e-6 m when 'fixed').", low=0.0)
    entry_position: float = param(0.0, 'm', 'Insertion position at which the tip reaches the '
                                  'tissue surface.')
    tissue_thickness: float = param(0.076, 'm', 'Tissue thickness along the path; '
                                    '0 = semi-infinite.', low=0.0, reason='0 = semi-infinite')
    velocity_source: str = param('auto', '', "Observer output driving the model: 'fast' (v_f, "
                                 "the needle velocity; a tissue state supplies the tissue's), "
                                 "'slow' (v_s, 001's relative velocity: the papers) or 'auto' "
                                 "('fast' with bristle_drive 'displacement', else 'slow').",
                                 choices=VELOCITY_SOURCES)
    bristle_drive: str = param('auto', '', "'displacement': the bristle state follows the "
                               'encoder displacement (no lag), the velocity enters only g(v), '
                               "sigma1 dz/dt and sigma2 v (Models II, III-A, III-B); 'velocity': "
                               "it integrates the velocity estimate (the papers); 'auto': "
                               "'displacement' when the tissue is known (tissue 'rigid' or "
                               "'kelvin_voigt'), else 'velocity' with 001's slow velocity (the "
                               'tissue may move and is not known: the papers\' estimator is the '
                               'safe one).', choices=BRISTLE_DRIVES)
    tissue: str = param('unknown', '', "What the tissue is: 'unknown' (the default: it may "
                        'move with the needle; needle_pipeline and process_bag learn it with '
                        "the tissue bank, tissue_search), 'rigid' (it does not move), "
                        "'kelvin_voigt' (a massless Kelvin-Voigt body dragged by the friction: "
                        'tissue_stiffness and tissue_damping, which identify fits).',
                        choices=TISSUES)
    tissue_stiffness: float = param(0.0, 'N/m', "k_t of the Kelvin-Voigt tissue (tissue: "
                                    "kelvin_voigt only; 0 with the other choices).", low=0.0)
    tissue_damping: float = param(0.0, 'N s/m', "c_t of the Kelvin-Voigt tissue (tissue: "
                                  "kelvin_voigt only, > 0 there; 0 with the other choices).",
                                  low=0.0, reason="a tissue not known is 'tissue: unknown', "
                                  'the default, no longer tissue_damping -1')
    displacement_deadband: float = param(-1.0, 'm', 'Width of the play operator on the encoder '
                                         "position that drives the bristles ('displacement'): "
                                         'one encoder count, so a servo dither within it is no '
                                         'motion; < 0 = learnt from the data (the smallest '
                                         'nonzero position step seen so far); 0 = the raw '
                                         'encoder.', low=-1.0, high=0.01,
                                         reason='-1 = learnt, 0 = the raw encoder position',
                                         advanced=True)
    damping_rate: str = param('velocity', '', "dz/dt of the bristle damping sigma1 dz/dt "
                              "('displacement'): 'velocity' from the velocity estimate at the "
                              "new state, 'step' the state's own change over the sample step "
                              '(no velocity lag: the choice for a causal velocity).',
                              choices=DAMPING_RATES)
    velocity_filter: float = param(0.002, 's', "Time constant of the encoder velocity "
                                   "('displacement' only): > 0, the velocity terms take the "
                                   'encoder displacement per step through a first-order '
                                   "low-pass of this time constant instead of the observer's "
                                   'velocity (far less lag live); 0 = the velocity given.',
                                   low=0.0, high=1.0,
                                   reason="0 = the observer's velocity")
    needle_radius: float = param(0.0, 'm', 'Outer radius r of the needle shaft (half its outer '
                                 'diameter): with the rotation joint (needle_rotation) '
                                 'spinning, the tangential slip omega r drives the vector '
                                 'bristle (the axial friction falls, the friction torque is '
                                 'predicted); 0 = no spin model (the 1-D model).', low=0.0,
                                 high=0.01)
    torque_memory: float = param(0.0, 's', "A spinning needle (needle_radius > 0): the wrench's "
                                 'torque.z against the predicted friction torque gives the '
                                 "friction's scale (the normal load's), fitted with this "
                                 'forgetting time and applied to the friction and the tip '
                                 'force (offline: process_bag, offline.estimate); 0 = the '
                                 'torque unused.', low=0.0)
    torque_scale_std: float = param(0.3, '-', "1-sigma of the prior on that scale around 1 "
                                    '(torque_memory > 0).', low=0.0, low_open=True)
    tissue_engagement: str = param('contact', '', "'contact': k_t and c_t are the whole "
                                   "tissue_thickness's and scale with the contact length (only "
                                   "the tissue along the shaft is dragged); 'whole': constant "
                                   '(also with tissue_thickness 0).', choices=TISSUE_ENGAGEMENTS)
    tip_free_margin: float = param(0.01, 'm', 'With tissue: unknown, the tissue '
                                   "bank's evidence counts the tip as free (the force all "
                                   'friction) this far behind the deepest point it reached: '
                                   'the extent of the tip zone, which lets go as the needle '
                                   'backs out. Nearer, the tip force is only bounded (not '
                                   'negative; while backing out, not above its value at the '
                                   'deepest point).', low=0.0)
    tissue_memory: float = param(5.0, 's', "Memory time of the tissue bank's evidence: each "
                                 "sample's log-likelihood decays as exp(-t / tissue_memory), so "
                                 'the posterior follows a tissue that changes (a new layer); '
                                 '0 = no forgetting (the whole recording counts).', low=0.0)
    model_error_floor: float = param(0.02, 'N', "The friction models' own error, beside the "
                                     "wrench noise learnt from the data: the tissue bank's "
                                     'error scale is sqrt(noise^2 + floor^2), and each '
                                     "estimate's 1-sigma includes it.", low=0.0, low_open=True)
    error_prior_samples: float = param(10.0, 'samples', "How much the tissue bank's prior on "
                                       "each hypothesis's error (the noise and the floor) "
                                       'weighs, in tip-free samples: each hypothesis learns '
                                       'its own error from its tip forces where the tip is free '
                                       '(a conjugate inverse-gamma prior: Student-t evidence).',
                                       low=0.0, low_open=True)
    tissue_search: str = param('grid', '', "With tissue: unknown, the tissue bank's "
                               "hypotheses beside the papers' model: 'grid' the rigid tissue "
                               'and Kelvin-Voigt tissue states (live and --causal 12: k_t 300, '
                               '3000, 30000 N/m x c_t/k_t 0.1, 1 s x either engagement; offline '
                               'with the zero-lag velocity 60: k_t 100-30000 N/m x 0.03-3 s, '
                               "the most likely refined); 'rigid' the rigid tissue alone; "
                               "'none' no bank (the papers' estimator throughout).",
                               choices=TISSUE_SEARCHES)

    def __post_init__(self) -> None:
        """Validate and normalise the whole set (raises ConfigError)."""
        self.validate_schema()
        if self.has_tissue_state:
            if not self.tissue_damping > 0.0:
                raise ConfigError(
                    f'tissue_damping={self.tissue_damping}: must be > 0 with tissue: '
                    'kelvin_voigt (a massless tissue body needs damping; tissue: rigid for '
                    'tissue that does not move)'
                )
            if self.drive != 'displacement':
                raise ConfigError(
                    "tissue='kelvin_voigt': the tissue state needs bristle_drive "
                    f"'displacement' or 'auto', not {self.bristle_drive!r} (the papers' "
                    'velocity-driven models take the tissue as rigid: tissue: rigid)'
                )
        elif self.tissue_stiffness != 0.0 or self.tissue_damping != 0.0:
            raise ConfigError(
                f'tissue_stiffness={self.tissue_stiffness:g}, tissue_damping='
                f'{self.tissue_damping:g} with tissue={self.tissue!r}: only tissue: '
                'kelvin_voigt takes them (write tissue: kelvin_voigt to use them; leave them '
                'out otherwise)'
            )
        check_range('mu_s', self.mu_s, at_least=self.mu_c,
                    reason=f'static friction must be >= mu_c={self.mu_c}')
        if self.contact_mode == 'fixed' and not self.contact_length > MIN_CONTACT_LENGTH:
            raise ConfigError(
                f'contact_length={self.contact_length}: must be > {MIN_CONTACT_LENGTH} '
                "when contact_mode='fixed' (a zero fixed contact gives no friction)"
            )

    @property
    def drive(self) -> str:
        """The bristle drive in use: ``bristle_drive`` with 'auto' resolved."""
        if self.bristle_drive != 'auto':
            return self.bristle_drive
        return 'displacement' if self.tissue_known else str(PAPER_OPTIONS['bristle_drive'])

    @property
    def source(self) -> str:
        """The velocity in use: ``velocity_source``, 'auto' resolved (:data:`VELOCITY_SOURCES`)."""
        if self.velocity_source != 'auto':
            return self.velocity_source
        return 'fast' if self.drive == 'displacement' else str(PAPER_OPTIONS['velocity_source'])

    @property
    def fallback(self) -> bool:
        """True when ``bristle_drive: auto`` falls back to the papers' estimator.

        The tissue is not known (``tissue: unknown``); the nodes say so at start.
        """
        return self.bristle_drive == 'auto' and self.drive == 'velocity'

    @property
    def notice(self) -> str:
        """What a node says at start about its estimator ('' for a known tissue)."""
        if not self.fallback:
            return ''
        if not self.chooses_tissue:
            choice = ("the friction runs the papers' estimator (001's slow velocity, "
                      'velocity-driven bristles; tissue_search: none)')
        else:
            states = ("the rigid-tissue model and Kelvin-Voigt tissue states"
                      if self.tissue_search == 'grid' else 'the rigid-tissue model')
            memory = (f'{self.tissue_memory:g} s of memory' if self.tissue_memory > 0.0
                      else 'no forgetting')
            choice = ("needle_pipeline and process_bag weigh a bank of tissue hypotheses, the "
                      f"papers' estimator and {states}, by the likelihood of their tip forces "
                      f'({memory}, error scale the learnt wrench noise and model_error_floor '
                      f'{self.model_error_floor:g} N) and publish the posterior mean with '
                      "its 1-sigma; friction_estimator alone keeps the papers'")
        return ('the tissue is not known (tissue: unknown): it may move with the needle, so '
                f'{choice}; identify fits a tissue state (its output file runs the suite\'s '
                'estimator with tissue: kelvin_voigt), or set tissue: rigid for tissue that '
                'does not move')

    @property
    def uses_torque(self) -> bool:
        """True when torque.z gives the friction's scale (torque_memory > 0, spinning)."""
        return self.torque_memory > 0.0 and self.needle_radius > 0.0

    @property
    def live_ignores(self) -> str:
        """What a live node says at start about the values it ignores ('' for none)."""
        if self.uses_torque:
            return (f'torque_memory={self.torque_memory:g}: the torque channel is used offline '
                    '(process_bag, offline.estimate); the live nodes read force.z only and '
                    'ignore it')
        return ''

    @classmethod
    def from_parameters(cls, mapping: Mapping[str, object]) -> Self:
        """As :meth:`ParameterConfig.from_parameters`, refusing the old tissue convention.

        A mapping that gives ``tissue_damping`` or ``tissue_stiffness`` without ``tissue`` is
        an old file's (:func:`old_tissue_form`): refused with what to write instead.
        """
        old = old_tissue_form(mapping)
        if old:
            raise ConfigError(old)
        return super().from_parameters(mapping)

    @property
    def tissue_known(self) -> bool:
        """True when the tissue is declared (``tissue`` rigid or kelvin_voigt)."""
        return self.tissue != 'unknown'

    @property
    def has_tissue_state(self) -> bool:
        """True when the friction drags a Kelvin-Voigt tissue (``tissue: kelvin_voigt``)."""
        return self.tissue == 'kelvin_voigt'

    @property
    def chooses_tissue(self) -> bool:
        """True when the pipeline runs the tissue bank (the tissue not known)."""
        return self.fallback and self.tissue_search != 'none'

    def still_tissue(self) -> FrictionConfig:
        """The rigid-tissue candidate of a tissue not known: ``tissue: rigid``."""
        return replace(self, tissue='rigid', tissue_stiffness=0.0, tissue_damping=0.0)

    def for_zero_lag(self) -> FrictionConfig:
        """The parameters with the zero-lag velocity given (offline): no encoder low-pass.

        ``velocity_filter`` trades lag for the encoder's quantisation noise live; the zero-lag
        velocity (forward-backward) has neither lag nor that noise, so it serves as it is.
        """
        return replace(self, velocity_filter=0.0) if self.velocity_filter > 0.0 else self

    def force_std(self, force: float) -> float:
        """A friction estimate's 1-sigma [N] with one model: the floor in contact, else 0."""
        return self.model_error_floor if force != 0.0 else 0.0

    @property
    def model_code(self) -> int:
        """Index of the model in :data:`MODELS` (the kernel's model code)."""
        return MODELS.index(self.model)

    @property
    def intensity(self) -> float:
        """Plateau intensity f [1/m] giving ``F_n(reference_length) = 1``."""
        return plateau_intensity(self.model, self.reference_length, self.ramp_width)


# --------------------------------------------------------------------------- the tissue bank's
# hypotheses beside the papers' model when the tissue is not known: the rigid tissue's
# (tissue: rigid) first, then Kelvin-Voigt tissue states on a grid (tissue_search: grid):
# offline with the zero-lag velocity the whole grid, the most likely over the whole recording
# taken (offline.whole_bag.search_tissue); live and --causal every other stiffness and time
# constant of it, weighted per sample (tissue_bank.TissueBank). tissue_search: rigid, the
# rigid tissue's alone; none, no bank.

#: The tissue states beside the rigid tissue: stiffness k_t [N/m] x time constant c_t / k_t
#: [s] x engagement, a grid wide enough for the reference tissues (Gellan 300 N/m and 3.3 s,
#: liver 300 N/m and 0.2 s, porcine tissue 400 N/m and 0.75 s, a firm one 8 kN/m and 0.04 s).
SEARCH_STIFFNESSES = (100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0)
SEARCH_TIME_CONSTANTS = (0.03, 0.1, 0.3, 1.0, 3.0)
#: Live (every sample, all candidates side by side) every other point of each axis: a decade
#: apart, 300-30000 N/m and 0.1-1 s (12 states with both engagements)
LIVE_STIFFNESSES = SEARCH_STIFFNESSES[1::2]
LIVE_TIME_CONSTANTS = SEARCH_TIME_CONSTANTS[1::2]


def tissue_candidates(friction_config: FrictionConfig, *, live: bool = False
                      ) -> list[FrictionConfig]:
    """The suite's models the tissue choice tries: the rigid tissue's first.

    Args:
        friction_config: The friction parameters (``tissue: unknown``).
        live: The live grid (:data:`LIVE_STIFFNESSES` x :data:`LIVE_TIME_CONSTANTS`), not the
            offline search's.

    """
    rigid = friction_config.still_tissue()
    if friction_config.tissue_search == 'none':
        return []
    if friction_config.tissue_search == 'rigid':
        return [rigid]
    stiffnesses, time_constants = ((LIVE_STIFFNESSES, LIVE_TIME_CONSTANTS) if live
                                   else (SEARCH_STIFFNESSES, SEARCH_TIME_CONSTANTS))
    return [rigid] + [replace(rigid, tissue='kelvin_voigt', tissue_stiffness=k,
                              tissue_damping=k * tau, tissue_engagement=engagement)
                      for k in stiffnesses for tau in time_constants
                      for engagement in TISSUE_ENGAGEMENTS]


def tissue_name(friction_config: FrictionConfig) -> str:
    """A candidate of the tissue choice in words, with the parameters that declare it."""
    if not friction_config.has_tissue_state:
        return "the rigid tissue's model (tissue: rigid)"
    return ('the tissue state tissue: kelvin_voigt, tissue_stiffness: '
            f'{friction_config.tissue_stiffness:g}, '
            f'tissue_damping: {friction_config.tissue_damping:g}, tissue_engagement: '
            f'{friction_config.tissue_engagement}')


def old_tissue_form(given: Mapping[str, object]) -> str:
    """What to write instead of the old ``tissue_damping`` -1 / 0 / > 0 convention.

    The old files said the tissue with numbers alone: ``tissue_damping`` -1 (the old default)
    not known, 0 rigid, > 0 a Kelvin-Voigt tissue state. ``tissue`` says it now, so a mapping
    without ``tissue`` that gives ``tissue_damping``, or a nonzero ``tissue_stiffness``, is an
    old file's (``tissue_damping: 0.0`` would otherwise turn a rigid tissue into one not known
    silently; ``tissue_stiffness: 0.0`` alone means the same in both forms and passes).

    Args:
        given: The parameters given (a file's section, the overrides), without defaults.

    Returns:
        The refusal's message naming the ``tissue`` line to write, or '' for the new form.

    """
    stiffness, damping = given.get('tissue_stiffness', 0.0), given.get('tissue_damping')
    if 'tissue' in given or (damping is None and stiffness == 0.0):
        return ''
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
               for v in (stiffness, 0.0 if damping is None else damping)):
        return ''  # not numbers: the schema's own message says so
    said = ', '.join(f'{name}={given[name]}' for name in ('tissue_stiffness', 'tissue_damping')
                     if name in given)
    head = (f'{said} without tissue: the tissue_damping -1 / 0 / > 0 convention is replaced '
            'by the parameter tissue')
    if damping is not None and damping < 0.0:  # type: ignore[operator]
        return (f"{head}; for a tissue not known write 'tissue: unknown' (the default) and "
                'drop tissue_damping and tissue_stiffness')
    if damping == 0.0 and stiffness == 0.0:
        return (f"{head}; for the rigid tissue write 'tissue: rigid' and drop tissue_damping "
                'and tissue_stiffness (tissue_damping 0 alone no longer declares it)')
    return (f"{head}; for a tissue state write 'tissue: kelvin_voigt' beside "
            'tissue_stiffness and tissue_damping (> 0)')


# --------------------------------------------------------------------------- runtime classes


class FrictionOutput(NamedTuple):
    """One friction sample.

    Attributes:
        force: Friction force F_f [N], with the sign of the motion it resists.
        bristle_state: Mean bristle deflection z [m].
        normal_load: Normalised normal load F_n [-].
        contact_length: Contact length L [m] used.
        relative_velocity: Relative velocity v [m/s] used.
        force_std: The force's 1-sigma [N].
        friction_torque: Friction torque about the needle axis [N m] (the tangential friction
            times the needle radius; 0 without spin).
        spin_velocity: Tangential slip at the shaft surface, omega r [m/s] (0 without spin).

    """

    force: float
    bristle_state: float
    normal_load: float
    contact_length: float
    relative_velocity: float
    force_std: float = 0.0
    friction_torque: float = 0.0
    spin_velocity: float = 0.0


class FrictionRun(NamedTuple):
    """Batch friction output, one entry per input sample (NaN where ``valid`` is False).

    ``force_std``: the force's 1-sigma [N] (:meth:`FrictionConfig.force_std`; the tissue
    bank's where it runs); ``friction_torque`` [N m] and ``spin_velocity`` (omega r [m/s]):
    :class:`FrictionOutput`'s.
    """

    force: FloatArray
    bristle_state: FloatArray
    normal_load: FloatArray
    contact_length: FloatArray
    relative_velocity: FloatArray
    reset: BoolArray
    valid: BoolArray
    force_std: FloatArray
    friction_torque: FloatArray
    spin_velocity: FloatArray
