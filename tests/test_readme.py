"""The README a newcomer reads once: short, its links and commands real, its parameter file right.

Checked from the text itself: its size and line width, every relative link, every file, bag and
executable its commands name, the papers cited by author and year (the numbers 000-004 are the
code's, mapped in docs/models.md), and the parameter file for "your own robot": each fact given
once reaches every stage that uses it, in process_bag's loader, in identify and in
needle_pipeline.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ros_harness import ROOT, RosContext, RosProcess

README = ROOT / 'README.md'
CFG = ROOT / 'src' / 'needle_force_estimator' / 'config'  # installed as $CFG
EST = 'needle_force_estimator'
MAX_LINES = 135  # "about 120"
MAX_WIDTH = 100


def text() -> str:
    return README.read_text(encoding='utf-8')


def robot_file(tmp_path: Path) -> Path:
    """The README's parameter file for your own robot (its one yaml block), as robot.yaml."""
    blocks = re.findall(r'```yaml\n(.*?)```', text(), flags=re.S)
    assert len(blocks) == 1, blocks
    path = tmp_path / 'robot.yaml'
    path.write_text(blocks[0])
    return path


def test_the_readme_is_short_and_no_line_is_wider_than_100() -> None:
    lines = text().splitlines()
    assert len(lines) <= MAX_LINES, len(lines)
    wide = [f'{n}: {len(line)}' for n, line in enumerate(lines, 1) if len(line) > MAX_WIDTH]
    assert not wide, wide


def test_the_two_commands_are_the_makefiles() -> None:
    readme = text()
    makefile = (ROOT / 'Makefile').read_text()
    for target in ('demo', 'test'):
        assert re.search(rf'^make {target}\b', readme, flags=re.M), target
        assert re.search(rf'^{target}:', makefile, flags=re.M), target
    assert (ROOT / '.ci' / 'run').read_text().strip().endswith('make test')


def test_every_relative_link_and_image_exists() -> None:
    links = re.findall(r'\]\(([^)#]+)(?:#[^)]*)?\)', text())
    relative = [link for link in links if '://' not in link]
    assert relative, 'no links'
    missing = [link for link in relative if not (ROOT / link).exists()]
    assert not missing, missing
    assert re.search(r'!\[[^\]]+\]\(docs/rerun/\w+\.png\)', text()), 'one picture'


def test_every_file_bag_and_executable_in_the_commands_exists() -> None:
    readme = text()
    commands = ' '.join(re.findall(r'```bash\n(.*?)```', readme, flags=re.S))
    files = re.findall(r'\$CFG/([\w.]+)', commands)
    assert files and all((CFG / name).is_file() for name in files), files
    paths = re.findall(r'\b((?:bags|benchmarks|tools)/[\w./]+)', commands)
    assert paths and all((ROOT / path).exists() for path in paths), paths
    executables = {
        EST: {'velocity_observer', 'friction_estimator', 'cutting_estimator', 'needle_pipeline',
              'bag_recorder', 'bag_player', 'process_bag', 'rerun_view', 'identify',
              'insertion_controller'},
        'needle_robot_sim': {'robot_sim'}}
    for package in ('needle_force_estimator', 'needle_robot_sim'):
        setup = (ROOT / 'src' / package / 'setup.py').read_text()
        assert executables[package] == set(re.findall(r"'(\w+) = ", setup)), package
    runs = re.findall(r'ros2 run (\w+) (\w+)', commands)
    assert runs and all(exe in executables[pkg] for pkg, exe in runs), runs
    # the table of what is in it names every executable in its first column
    listed = {name for row in re.findall(r'^\| (.+?) \|', readme, flags=re.M)
              for name in re.findall(r'`(\w+)`', row)}
    assert set().union(*executables.values()) <= listed, listed


def test_papers_are_cited_by_author_and_year_and_the_numbers_are_mapped() -> None:
    readme = text()
    assert not re.findall(r'(?<![-\w.])00[0-4](?![-\w])', readme), 'a paper by its number'
    for citation in ('Asadian et al. 2012', 'Asadian et\nal. 2013', 'Hing et al. 2007',
                     'Khadem et al. 2016'):
        assert citation.replace('\n', ' ') in readme.replace('\n', ' '), citation
    models = (ROOT / 'docs' / 'models.md').read_text()
    for number, cited in (('001', 'Asadian et al. 2012'), ('002', 'Asadian et al. 2013'),
                          ('003', 'Hing et al. 2007'), ('004', 'Khadem et al. 2016')):
        assert re.search(rf'^\| {number} \| {cited} \|', models, flags=re.M), number
    assert re.search(r'^\| 000 \|', models, flags=re.M)


def test_the_robot_file_gives_each_fact_once_and_every_stage_gets_it(tmp_path: Path) -> None:
    from needle_force_estimator.offline.whole_bag import load_configs

    path = robot_file(tmp_path)
    keys = re.findall(r'^\s+(\w+):', path.read_text(), flags=re.M)
    facts = [k for k in keys if k != 'ros__parameters']
    assert len(facts) == len(set(facts)), facts
    configs = load_configs(path)
    assert configs.friction.entry_position == configs.cutting.entry_position == 0.02
    assert configs.cutting.mass == 0.044058
    assert configs.friction.tissue_thickness == 0.12
    assert (configs.friction.model, configs.friction.contact_mode) == ('III-B', 'detected')
    assert configs.observer.joint == 'needle_insertion'


def test_identify_takes_the_robot_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """identify reads the ``/**`` section as the nodes do (it refused it as unknown once)."""
    from needle_force_estimator.cli import identify

    report = tmp_path / 'report'
    code = identify.main(['--predict', str(ROOT / 'bags' / 'identification_case1'),
                          '--params-file', str(robot_file(tmp_path)), '--report', str(report)])
    assert code == 0, capsys.readouterr().err
    assert (report / 'report.md').is_file()
    misspelt = tmp_path / 'misspelt.yaml'
    misspelt.write_text(robot_file(tmp_path).read_text().replace('entry_position',
                                                                 'entry_positon'))
    assert identify.main(['--predict', str(ROOT / 'bags' / 'identification_case1'),
                          '--params-file', str(misspelt), '--report', str(tmp_path / 'r2')]) == 2
    assert "did you mean 'entry_position'" in capsys.readouterr().err


def test_needle_pipeline_takes_the_robot_file(ros: RosContext, tmp_path: Path) -> None:
    with RosProcess(EST, 'needle_pipeline',
                    ros_args=['--params-file', str(robot_file(tmp_path))]) as proc:
        assert ros.spin_until(lambda: 'cutting.entry_position=' in proc.output(), 60.0), \
            proc.output()
    start = proc.output()
    for given in ('friction.entry_position=0.02*', 'cutting.entry_position=0.02*',
                  'friction.model=III-B*', 'friction.contact_mode=detected*',
                  'cutting.mass=0.044058*'):
        assert given in start, (given, start)
