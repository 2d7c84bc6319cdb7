"""The set-up's facts, each declared once (core.pipeline, pure)."""

from __future__ import annotations

import math

import pytest

from needle_common.params import ConfigError
from needle_force_estimator.core.cutting import tare_line
from needle_force_estimator.core.pipeline import merge, share, shared_names


def test_the_surface_is_the_one_fact_two_stages_declare() -> None:
    assert shared_names() == {'entry_position': ('friction', 'cutting')}


def test_a_fact_given_to_one_stage_reaches_the_others_and_tracks_the_contact() -> None:
    shared = share({'friction': {'entry_position': 0.02, 'sigma0': 1.0}})
    assert shared.values['cutting'] == {'entry_position': 0.02}
    assert shared.values['friction']['contact_mode'] == 'tracked'
    assert shared.derived == {'observer': (), 'friction': ('contact_mode',),
                              'cutting': ('entry_position',)}
    assert shared.warnings == []
    # a contact mode given is kept
    assert share({'cutting': {'entry_position': 0.0}, 'friction': {
        'contact_mode': 'detected', 'sigma0': 1.0}}).values['friction']['contact_mode'] == \
        'detected'


def test_two_values_of_one_fact_are_refused() -> None:
    with pytest.raises(ConfigError, match=r'^friction.entry_position=0.02 but cutting.'
                       r'entry_position=0: one fact of the set-up, one value'):
        share({'friction': {'entry_position': 0.02}, 'cutting': {'entry_position': 0}})
    assert share({'friction': {'entry_position': 0.0},
                  'cutting': {'entry_position': 0}}).values['cutting']['entry_position'] == 0


def test_a_later_source_moves_the_fact_for_every_stage() -> None:
    merged = merge([{'friction': {'entry_position': 0.0}, 'cutting': {'entry_position': 0.0}},
                    {'friction': {'entry_position': 0.02}}])
    assert merged['cutting']['entry_position'] == merged['friction']['entry_position'] == 0.02


def test_values_the_fixed_mode_ignores_are_warnings() -> None:
    thickness = share({'friction': {'tissue_thickness': 0.1, 'sigma0': 1.0}}).warnings
    assert [w for _, w in thickness] == [
        'friction.tissue_thickness=0.1 is not used: contact_mode fixed takes contact_length; '
        'give entry_position (the tissue surface) to track the contact from it, or '
        'contact_mode: detected']
    fixed = share({'friction': {'contact_mode': 'fixed', 'entry_position': 0.01,
                                'sigma0': 1.0}}).warnings
    assert len(fixed) == 1 and fixed[0][1].startswith(
        'friction.entry_position=0.01 is not used by the friction')


def test_the_built_in_gellan_friction_is_a_warning_naming_identify() -> None:
    (stage, line), = share({}).warnings
    assert stage == 'friction' and 'Gellan' in line and 'identify' in line
    assert share({'friction': {'mu_c': 0.5}}).warnings == []


def test_the_tare_at_contact_in_words() -> None:
    assert tare_line(None, math.nan, 50, 0.0) == ('', False)
    line, missed = tare_line(0, 0.0, 50, 0.02)
    assert missed and line.startswith('the F/T tare never completed before contact') \
        and 'entry_position=0.02 m' in line
    assert tare_line(None, 0.0, 50, 0.0)[1]  # offline: no bias at contact
    assert tare_line(50, 0.25, 50, 0.0) == ('F/T tare done before contact: bias 0.2500 N',
                                            False)
    assert '12 of 50 samples' in tare_line(12, 0.25, 50, 0.0)[0]
    assert not tare_line(0, 0.0, 0, 0.0)[1]  # tare_samples 0: the user's choice
