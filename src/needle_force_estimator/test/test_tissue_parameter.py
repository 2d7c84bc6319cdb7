"""The ``tissue`` parameter: unknown | rigid | kelvin_voigt, and the old numeric form refused.

Each choice's meaning (drive, bank, kernel), the cross-field rules, the refusal of the old
``tissue_damping`` -1 / 0 / > 0 convention with the line to write (in code, in the parameter
files process_bag and identify read), and what identify and the tissue bank write.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from needle_common.params import ConfigError
from needle_force_estimator.cli import identify, process_bag
from needle_force_estimator.core import friction
from needle_force_estimator.core.friction_config import (
    TISSUES,
    FrictionConfig,
    old_tissue_form,
    tissue_candidates,
    tissue_name,
)
from needle_force_estimator.identify.fit import model_config
from needle_force_estimator.offline.whole_bag import read_configs

ROOT = Path(__file__).resolve().parents[3]
STATE = {'tissue': 'kelvin_voigt', 'tissue_stiffness': 300.0, 'tissue_damping': 60.0}


def _insertion() -> tuple[np.ndarray, ...]:
    """2 s at 5 mm/s through a 76 mm contact, encoder counts of 0.25 um."""
    stamps = np.arange(2000) * 1e-3
    velocity = np.full(stamps.size, 5e-3)
    position = np.round(velocity * stamps / 2.5e-7) * 2.5e-7
    return stamps, velocity, position


def test_the_three_choices_and_their_estimators() -> None:
    assert TISSUES == ('unknown', 'rigid', 'kelvin_voigt')
    unknown, rigid = FrictionConfig(), FrictionConfig(tissue='rigid')
    state = FrictionConfig.from_parameters(STATE)
    # unknown (the default): the papers' estimator alone, the bank beside it in the pipeline
    assert (unknown.tissue, unknown.drive, unknown.fallback, unknown.chooses_tissue) == \
        ('unknown', 'velocity', True, True)
    assert (unknown.tissue_stiffness, unknown.tissue_damping) == (0.0, 0.0)
    # rigid and kelvin_voigt: the suite's displacement-driven estimator, no bank
    for known in (rigid, state):
        assert (known.tissue_known, known.drive, known.chooses_tissue, known.notice) == \
            (True, 'displacement', False, '')
    assert (rigid.has_tissue_state, state.has_tissue_state) == (False, True)
    # the kernel: the rigid tissue's relative velocity is the needle's; a soft tissue is dragged
    # along at first (the relative velocity far below the needle's); a very stiff one is the
    # rigid tissue to within its little give
    stamps, velocity, position = _insertion()
    runs = {name: friction.run(stamps, velocity, 0.076, cfg, position=position)
            for name, cfg in (('rigid', rigid), ('soft', state), ('stiff', dataclasses.replace(
                state, tissue_stiffness=1e7, tissue_damping=1e5)))}
    np.testing.assert_allclose(runs['rigid'].relative_velocity[20:], 5e-3, rtol=1e-3)
    assert np.mean(runs['soft'].relative_velocity[10:300]) < 0.5 * 5e-3
    np.testing.assert_allclose(runs['stiff'].force[20:], runs['rigid'].force[20:], rtol=2e-3)


@pytest.mark.parametrize('changes, message', [
    ({'tissue': 'kelvin_voigt'}, 'tissue_damping=0.0: must be > 0 with tissue: kelvin_voigt'),
    ({**STATE, 'bristle_drive': 'velocity'},
     "tissue='kelvin_voigt': the tissue state needs bristle_drive 'displacement' or 'auto'"),
    ({'tissue': 'rigid', 'tissue_stiffness': 300.0, 'tissue_damping': 60.0},
     "tissue_stiffness=300, tissue_damping=60 with tissue='rigid': only tissue: kelvin_voigt "
     'takes them'),
    ({'tissue_damping': 60.0}, "with tissue='unknown': only tissue: kelvin_voigt takes them"),
    ({'tissue_stiffness': -1.0}, 'tissue_stiffness=-1.0: must be >= 0.0'),
    ({'tissue_damping': -1.0}, "tissue_damping=-1.0: must be >= 0.0 (a tissue not known is "
     "'tissue: unknown', the default, no longer tissue_damping -1)"),
    ({'tissue': 'viscoelastic'}, "tissue='viscoelastic': must be one of 'unknown', 'rigid', "
     "'kelvin_voigt'"),
])
def test_the_values_that_do_not_go_together_are_refused(changes: dict[str, object],
                                                        message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        FrictionConfig(**changes)  # type: ignore[arg-type]
    assert message in str(caught.value)


def test_a_pure_damper_is_a_kelvin_voigt_tissue_without_spring() -> None:
    # both values physical, >= 0: k_t 0 is a tissue that flows (the kernel's dashpot)
    cfg = FrictionConfig(tissue='kelvin_voigt', tissue_damping=50.0)
    assert cfg.has_tissue_state and cfg.tissue_stiffness == 0.0


OLD = [
    ({'tissue_damping': -1.0}, "tissue_damping=-1.0 without tissue: the tissue_damping -1 / 0 "
     "/ > 0 convention is replaced by the parameter tissue; for a tissue not known write "
     "'tissue: unknown' (the default) and drop tissue_damping and tissue_stiffness"),
    ({'tissue_damping': 0.0}, "for the rigid tissue write 'tissue: rigid' and drop "
     'tissue_damping and tissue_stiffness (tissue_damping 0 alone no longer declares it)'),
    ({'tissue_stiffness': 0.0, 'tissue_damping': 0.0}, "write 'tissue: rigid'"),
    ({'tissue_stiffness': 300.0, 'tissue_damping': 60.0}, "tissue_stiffness=300.0, "
     "tissue_damping=60.0 without tissue: the tissue_damping -1 / 0 / > 0 convention is "
     "replaced by the parameter tissue; for a tissue state write 'tissue: kelvin_voigt' "
     'beside tissue_stiffness and tissue_damping (> 0)'),
    ({'tissue_stiffness': 300.0}, "write 'tissue: kelvin_voigt'"),
]


@pytest.mark.parametrize('given, message', OLD)
def test_the_old_form_is_refused_with_the_line_to_write(given: dict[str, object],
                                                        message: str) -> None:
    assert message in old_tissue_form(given)
    with pytest.raises(ConfigError) as caught:
        FrictionConfig.from_parameters({**given, 'model': 'III-B'})
    assert message in str(caught.value)


def test_the_new_form_and_full_sets_pass() -> None:
    assert old_tissue_form({}) == old_tissue_form({'model': 'II'}) == ''
    assert old_tissue_form({'tissue_stiffness': 0.0}) == ''  # the same in both forms
    assert old_tissue_form({'tissue': 'rigid', 'tissue_damping': 0.0}) == ''
    assert old_tissue_form({'tissue_damping': 'soft'}) == ''  # the schema's message instead
    for cfg in (FrictionConfig(), FrictionConfig(tissue='rigid'),
                FrictionConfig.from_parameters(STATE)):
        assert FrictionConfig.from_parameters(cfg.to_parameters()) == cfg


def _section(path: Path, values: dict[str, object]) -> Path:
    body = ''.join(f'    {name}: {value}\n' for name, value in values.items())
    path.write_text(f'/**/friction_estimator:\n  ros__parameters:\n{body}')
    return path


def test_a_parameter_file_in_the_old_form_is_refused(tmp_path: Path) -> None:
    old = _section(tmp_path / 'old.yaml', {'tissue_damping': 0.0})
    with pytest.raises(ConfigError, match="write 'tissue: rigid'"):
        read_configs(old)
    # files layer: a preset's tissue with a later file's damping is the new form
    preset = _section(tmp_path / 'preset.yaml', STATE)
    tweak = _section(tmp_path / 'tweak.yaml', {'tissue_damping': 80.0})
    friction_config = read_configs([preset, tweak]).configs.friction
    assert (friction_config.tissue, friction_config.tissue_damping) == ('kelvin_voigt', 80.0)


def test_process_bag_and_identify_say_what_to_write(tmp_path: Path, capsys) -> None:
    old = _section(tmp_path / 'old.yaml', {'tissue_damping': -1.0})
    assert process_bag.main([str(ROOT / 'bags' / 'identification_case1'),
                             str(tmp_path / 'out'), '--params-file', str(old), '--quiet']) == 2
    assert "write 'tissue: unknown' (the default)" in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()
    fitted = _section(tmp_path / 'fitted.yaml', {'tissue_stiffness': 300.0,
                                                  'tissue_damping': 60.0})
    fitted.write_text(fitted.read_text() + '/**/cutting_estimator:\n  ros__parameters:\n'
                      '    mass: 0.013\n')
    assert identify.main(['--predict', str(ROOT / 'bags' / 'identification_case1'),
                          '--params-file', str(fitted), '--report', str(tmp_path / 'r')]) == 2
    assert "write 'tissue: kelvin_voigt' beside" in capsys.readouterr().err


def test_identify_and_the_bank_declare_the_tissue_they_build() -> None:
    base = FrictionConfig(bristle_drive='displacement')  # identify's base: tissue not known
    fitted = model_config(base, 'III-B', {'tissue_stiffness': 250.0, 'tissue_damping': 90.0})
    assert fitted.tissue == fitted.to_parameters()['tissue'] == 'kelvin_voigt'
    rigid = model_config(FrictionConfig(tissue='rigid'), 'II', {'sigma0': 900.0})
    assert rigid.tissue == 'rigid'
    for live in (True, False):
        candidates = tissue_candidates(FrictionConfig(), live=live)
        assert [c.tissue for c in candidates] == \
            ['rigid'] + ['kelvin_voigt'] * (len(candidates) - 1)
        assert all(c.tissue_damping > 0.0 for c in candidates[1:])
    only = tissue_candidates(FrictionConfig(tissue_search='rigid'))
    assert [(c.tissue, c.tissue_stiffness, c.tissue_damping) for c in only] == \
        [('rigid', 0.0, 0.0)]
    assert tissue_name(candidates[0]) == "the rigid tissue's model (tissue: rigid)"
    assert tissue_name(candidates[1]).startswith(
        'the tissue state tissue: kelvin_voigt, tissue_stiffness: 100, tissue_damping: 3, ')
