"""Fault suite: hostile offline inputs to the CLI, each refused with one line and exit 2.

Every case runs the command in this process (cli.main) and checks three things: the exit
code, that stderr is one `error:` line naming the problem, and that nothing was written where
it must not be.
"""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.core.filenames import plain_name_problem

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def scenario_file(tmp_path: Path, replace: dict[str, str] | None = None,
                  base: str = 'straight_test1', name: str = 'hostile.yaml') -> Path:
    """Write a copy of a shipped scenario with `key: value` lines replaced (by key)."""
    lines = (CONFIG / f'{base}.yaml').read_text(encoding='utf-8').splitlines()
    replace = dict(replace or {})
    out = []
    for line in lines:
        key = line.strip().split(':', 1)[0]
        if key in replace and ':' in line:
            indent = line[:len(line) - len(line.lstrip())]
            out.append(f'{indent}{key}: {replace.pop(key)}')
        else:
            out.append(line)
    assert not replace, f'keys not in {base}.yaml: {replace}'
    path = tmp_path / name
    path.write_text('\n'.join(out) + '\n', encoding='utf-8')
    return path


def refused(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    """Run the CLI; assert exit 2 and one error line holding every needle; return it."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# ---------------------------------------------------------------------------------------
# Names that become paths.

@pytest.mark.parametrize('name, problem', [
    ('', 'is empty'), ('.', 'not a file name'), ('..', 'not a file name'),
    ('a/b', 'contains "/"'), ('/abs/important', 'contains "/"'),
    ('../../escaped', 'contains "/"'), ('two\nlines', 'control character'),
    ('nul\0byte', 'control character'), ('x' * 256, 'longer than 255 bytes'),
])
def test_plain_name_problem_refuses_what_is_not_one_component(name: str, problem: str) -> None:
    found = plain_name_problem(name)
    assert found is not None and problem in found


@pytest.mark.parametrize('name', ['straight_test1', 'a.b-c_d', 'x' * 255, 'été', '...'])
def test_plain_name_problem_accepts_one_component(name: str) -> None:
    assert plain_name_problem(name) is None
    assert Path(name).name == name  # what the property means: one path component


@pytest.mark.parametrize('yaml_name', ['"/tmp/abs/important"', '"../../escaped"',
                                       '"two\\nlines"', '".."', '""'])
def test_compare_csv_refuses_a_scenario_name_that_is_a_path(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], yaml_name: str) -> None:
    work = tmp_path / 'work'
    out = work / 'out'
    out.mkdir(parents=True)
    path = scenario_file(work, {'scenario': yaml_name})
    refused(capsys, ['compare', str(path), '--duration', '0.5', '--csv', str(out)],
            'scenario:', 'plain file name')
    # Nothing written anywhere under tmp_path but the scenario file itself.
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob('*') if p.is_file()) == [
        Path('work/hostile.yaml')]


def test_compare_csv_writes_only_inside_the_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'out'
    path = scenario_file(tmp_path, {'scenario': 'plain'})
    assert main(['compare', str(path), '--duration', '0.5', '--csv', str(out),
                 '--laws', 'cascade']) == 0
    assert [p.name for p in out.iterdir()] == ['plain-cascade.csv']
    assert re.search(r'csv: \S*out/plain-cascade\.csv', capsys.readouterr().out)


# ---------------------------------------------------------------------------------------
# bag repair on damaged length and opcode fields: the loss counted from the data.

def _clock(sec: int) -> bytes:
    from unicycle_tracking.bag.schemas import jazzy_typestore

    types = jazzy_typestore()
    msg = types.types['rosgraph_msgs/msg/Clock'](
        clock=types.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=0))
    return bytes(types.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock'))


def small_bag(path: Path, count: int, *, finished: bool) -> Path:
    """Write `count` messages on two topics in many chunks; finished or as a kill leaves it."""
    from unicycle_tracking.bag import BagWriter

    writer = BagWriter(path, flush_interval=3600, chunk_size=1500)
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    writer.add_topic('/other', 'rosgraph_msgs/msg/Clock')
    for i in range(count):
        writer.write('/clock' if i % 3 else '/other', 1000 + i, _clock(i))
    mcap_path = writer.mcap_path
    if finished:
        writer.close()
    else:
        writer.flush()
        assert writer._file is not None
        writer._file._stream.close()  # no summary, no footer, no metadata.yaml
    return mcap_path


def chunks_of(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, record size, messages) of each chunk, walking the records as mcap lays them."""
    from io import BytesIO
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    found, offset = [], 8
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, offset)
        if opcode == Opcode.DATA_END:
            break
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(ReadDataStream(BytesIO(data[offset + 9:offset + 9 + length])))
            messages = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            found.append((offset, 9 + length, messages))
        offset += 9 + length
    return found


def mcap_count(path: Path) -> int:
    """Messages in a (valid) MCAP file, read by the mcap library's reader with its summary."""
    from mcap.reader import make_reader

    with path.open('rb') as stream:
        return sum(1 for _ in make_reader(stream).iter_messages())


DAMAGE = {
    'opcode changed': lambda data, at: data.__setitem__(at, 0x42),
    'opcode made data end': lambda data, at: data.__setitem__(at, 0x0F),
    'length 5': lambda data, at: data.__setitem__(slice(at + 1, at + 9),
                                                  (5).to_bytes(8, 'little')),
    'length flipped': lambda data, at: data.__setitem__(
        slice(at + 1, at + 9), bytes(b ^ 0xFF for b in data[at + 1:at + 9])),
    'length 1e12': lambda data, at: data.__setitem__(slice(at + 1, at + 9),
                                                     (10 ** 12).to_bytes(8, 'little')),
}


@pytest.mark.parametrize('finished', [True, False], ids=['finished', 'unfinished'])
@pytest.mark.parametrize('damage', sorted(DAMAGE))
def test_repair_counts_the_messages_of_a_damaged_chunk_and_resynchronises(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str, finished: bool
) -> None:
    count = 600
    source = small_bag(tmp_path / 'bag', count, finished=finished)
    data = bytearray(source.read_bytes())
    chunks = chunks_of(bytes(data))
    assert len(chunks) > 6 and sum(m for _, _, m in chunks) == count
    at, _, lost = chunks[len(chunks) // 3]  # a chunk early on: many good ones follow it
    DAMAGE[damage](data, at)
    source.write_bytes(bytes(data))
    assert main(['bag', 'repair', str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    assert f'recovered {count - lost} messages' in out, out
    assert f'{lost} messages lost' in out and '1 corrupt record(s) dropped' in out, out
    assert mcap_count(source) == count - lost  # the true count, read back by mcap
    assert (source.parent / (source.name + '.broken')).read_bytes() == bytes(data)
    assert not list(source.parent.glob('*.repairing'))


def test_repair_refuses_a_header_only_mcap_and_leaves_nothing_behind(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mcap.writer import Writer

    bag = tmp_path / 'bag'
    bag.mkdir()
    path = bag / 'bag_0.mcap'
    with path.open('wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        stream.flush()
        head = stream.tell()
    original = path.read_bytes()
    assert len(original) == head > 8  # magic and a Header record, nothing else
    refused(capsys, ['bag', 'repair', str(bag)], str(path), 'nothing to recover')
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap']
    assert path.read_bytes() == original


def test_a_failed_repair_leaves_no_repairing_file(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from unicycle_tracking.bag import BagRepairError, repair_bag
    from unicycle_tracking.bag import writer as writer_module

    source = small_bag(tmp_path / 'bag', 50, finished=False)
    original = source.read_bytes()

    def full_disk(self: object, serialized_metadata: str) -> None:
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(writer_module.McapFile, 'finish', full_disk)
    with pytest.raises(BagRepairError, match='No space left'):
        repair_bag(tmp_path / 'bag')
    assert sorted(p.name for p in source.parent.iterdir()) == [source.name]
    assert source.read_bytes() == original


# ---------------------------------------------------------------------------------------
# The sampled loop's stability limit, k·dt < 2 (core/law/sampling.py).

def test_a_scenario_past_the_sampled_stability_limit_is_refused_with_the_numbers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = scenario_file(tmp_path, {'k_mu': '4.0'})
    # k_mu·dt = 4.0 × 0.5 = 2 exactly: the limit itself is refused.
    refused(capsys, ['simulate', str(path), '--dt', '0.5', '--out', str(tmp_path / 'x.csv')],
            'unstable', 'dt = 0.5 s', 'k_mu·dt = 2 ')
    assert not (tmp_path / 'x.csv').exists()
    # 4.0 × 0.49 = 1.96: stable, but it rings: a warning, and the run goes on.
    assert main(['simulate', str(path), '--dt', '0.49', '--out', str(tmp_path / 'x.csv')]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('warning: ') and 'k_mu·dt = 1.96' in err[0]
    # 4.0 × 0.25 = 1: at the caution level, not past it: silent.
    assert main(['bounds', str(path)]) == 0 and capsys.readouterr().err == ''


def test_a_realtime_timer_loop_is_judged_at_its_control_rate(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (CONFIG / 'straight_test1.yaml').read_text(encoding='utf-8').replace(
        '    gains:', '    mode: realtime\n    control_trigger: timer\n'
                     '    control_rate: 1.5\n    gains:')
    path = tmp_path / 'timer.yaml'
    path.write_text(text, encoding='utf-8')
    # dt = 0.01 is fine, but the timer runs every 1 / 1.5 s: 3.3 / 1.5 = 2.2.
    refused(capsys, ['bounds', str(path)], '1 / control_rate = 0.667 s', 'k_mu·dt = 2.2')


def test_a_gain_update_past_the_limit_is_refused_by_the_core() -> None:
    from unicycle_tracking.core.controller.tracking import TrackingCore
    from unicycle_tracking.core.errors import ConfigError
    from unicycle_tracking.core.law.cascade import Gains
    from unicycle_tracking.core.reference.envelope import Envelope

    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.0, 1.0, 0.0), control_period=0.1)
    with pytest.raises(ConfigError, match=r'k_mu·dt = 2 .*dt = 0.1 s|dt = 0.1 s.*k_mu·dt = 2 '):
        core.set_gains(Gains(0.5, 20.0))
    assert core.gains == Gains(0.5, 3.3)  # the old gains stay
    core.set_gains(Gains(0.5, 15.0))  # 1.5: accepted, and flagged
    stability = core.sampled_stability()
    assert core.gains == Gains(0.5, 15.0) and stability is not None and stability.caution
    assert stability.k_mu_dt == pytest.approx(1.5)


# ---------------------------------------------------------------------------------------
# An envelope nobody gave.

@pytest.mark.parametrize('given, missing', [
    ('{from_profile: false}', 'envelope.v_r_min, envelope.v_r_max, envelope.omega_r_max are'),
    ('{from_profile: false, v_r_min: 1.6, v_r_max: 1.6}', 'envelope.omega_r_max is'),
])
def test_an_envelope_that_is_not_from_the_profile_needs_every_value(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], given: str, missing: str) -> None:
    text = (CONFIG / 'curvilinear.yaml').read_text(encoding='utf-8')
    text = text.replace('    gains:', f'    envelope: {given}\n    gains:', 1)
    path = tmp_path / 'envelope.yaml'
    path.write_text(text, encoding='utf-8')
    refused(capsys, ['bounds', str(path)], f'{missing} not given', 'from_profile is false')


def test_an_envelope_given_in_full_is_used_as_given(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from unicycle_tracking.core.law.bounds import compute_bounds
    from unicycle_tracking.core.law.cascade import Gains
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.reference.envelope import Envelope

    text = (CONFIG / 'curvilinear.yaml').read_text(encoding='utf-8').replace(
        '    gains:', '    envelope: {from_profile: false, v_r_min: 1.0, v_r_max: 1.0, '
                     'omega_r_max: 0.2}\n    gains:', 1)
    path = tmp_path / 'envelope.yaml'
    path.write_text(text, encoding='utf-8')
    scenario = load_scenario(path)
    assert scenario.envelope == Envelope(1.0, 1.0, 0.2)
    assert main(['bounds', str(path), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['envelope'] == {'v_r_min': 1.0, 'v_r_max': 1.0, 'omega_r_max': 0.2}
    (row,) = [r for r in data['rows'] if r['key'] == 's']
    gains = Gains(scenario.gains.k_e, scenario.gains.k_mu)
    assert row['proof'] == pytest.approx(compute_bounds(gains, Envelope(1.0, 1.0, 0.2)).s)
    # ...which the placeholders (omega_r_max 0) would have got wrong.
    assert row['proof'] != pytest.approx(compute_bounds(gains, Envelope(1.0, 1.0, 0.0)).s)


# ---------------------------------------------------------------------------------------
# Unbounded inputs: devices, FIFOs, folders, huge files, deep YAML, huge runs.

def _fifo(tmp_path: Path, name: str) -> Path:
    import os

    path = tmp_path / name
    os.mkfifo(path, 0o600)
    return path


@pytest.mark.timeout(30)
def test_a_scenario_that_is_not_a_regular_file_is_refused_without_reading_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refused(capsys, ['bounds', '/dev/zero'], '/dev/zero: is a device')
    refused(capsys, ['bounds', str(_fifo(tmp_path, 'pipe.yaml'))], 'is a FIFO')  # no writer
    (tmp_path / 'folder.yaml').mkdir()
    refused(capsys, ['bounds', str(tmp_path / 'folder.yaml')], 'is a folder')


@pytest.mark.timeout(30)
@pytest.mark.parametrize('target, kind', [('/dev/zero', 'is a device'), ('pipe.csv', 'is a FIFO')])
def test_a_profile_path_that_is_not_a_regular_file_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], target: str, kind: str) -> None:
    if target == 'pipe.csv':
        _fifo(tmp_path, target)
    text = (CONFIG / 'straight_test1.yaml').read_text(encoding='utf-8')
    profile = text[text.index('    profile:'):text.index('    start:')]
    text = text.replace(profile, f'    profile:\n      type: file\n      path: {target}\n')
    path = tmp_path / 'file_profile.yaml'
    path.write_text(text, encoding='utf-8')
    refused(capsys, ['bounds', str(path)], kind, 'trajectory file')


def test_a_file_over_the_cap_is_refused_from_its_size(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.core.textfiles import SCENARIO_FILE_LIMIT

    path = scenario_file(tmp_path)
    with path.open('a', encoding='utf-8') as stream:
        stream.write('#' * SCENARIO_FILE_LIMIT + '\n')  # a comment: valid YAML, only too big
    refused(capsys, ['bounds', str(path)], 'MiB, more than the 1 MiB')


@pytest.mark.timeout(30)
@pytest.mark.parametrize('shape', ['flow', 'block'])
def test_deeply_nested_yaml_is_refused_without_recursion(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], shape: str) -> None:
    head = '/**:\n  ros__parameters:\n'
    if shape == 'flow':  # 500 levels: PyYAML's composer alone raises RecursionError
        body = '    deep: ' + '[' * 500 + ']' * 500 + '\n'
    else:
        body = ''.join('  ' * (i + 2) + f'k{i}:\n' for i in range(1500)) + '  ' * 1502 + 'v: 1\n'
        body = body[:1 << 19]  # under the size cap: the depth is what is refused
        body = body[:body.rindex('\n') + 1] + '  ' * (body.count('\n') + 1) + 'v: 1\n'
    path = tmp_path / 'deep.yaml'
    path.write_text(head + body, encoding='utf-8')
    refused(capsys, ['bounds', str(path)], 'nested more than 32 levels deep')


@pytest.mark.timeout(30)
def test_many_keys_and_alias_bombs_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    head = '/**:\n  ros__parameters:\n'
    many = tmp_path / 'many.yaml'
    many.write_text(head + ''.join(f'    k{i}: 1\n' for i in range(70_000)), encoding='utf-8')
    assert many.stat().st_size < 1 << 20  # not refused for its size
    refused(capsys, ['bounds', str(many)], 'more than 50000 YAML nodes')
    # Nine levels of ten aliases each stand for 10^9 values in a 700-byte file.
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(head + '    a0: &a0 {x: 1.0}\n' + ''.join(
        f'    a{i}: &a{i} {{' + ', '.join(f'k{j}: *a{i - 1}' for j in range(10)) + '}\n'
        for i in range(1, 10)), encoding='utf-8')
    refused(capsys, ['bounds', str(bomb)], 'once its aliases are expanded')


def test_a_simulation_too_big_to_run_is_refused_before_it_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 1e6 s / 1e-5 s = 1e11 steps.
    refused(capsys, ['simulate', 'straight_test1', '--dt', '1e-5', '--duration', '1e6',
                     '--out', str(tmp_path / 'x.csv')], 'is 1e+11 steps', 'more than the 2e+06')
    refused(capsys, ['compare', 'straight_test1', '--dt', '1e-5', '--duration', '1e6'],
            'is 1e+11 steps')
    assert not (tmp_path / 'x.csv').exists()


def test_a_continuous_integration_that_would_not_end_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from unicycle_tracking.core.sim import pure as simulator

    # Stiff but valid gains (k_mu = 900 1/s, k_mu·dt = 0.9 at dt = 1e-3): DOP853 at rtol
    # 1e-12 needs thousands of evaluations per simulated second. A small budget keeps the
    # test fast; the mechanism is the one that stops the default budget.
    monkeypatch.setattr(simulator, 'MAX_EVALUATIONS', 5000)
    path = scenario_file(tmp_path, {'k_e': '100.0', 'k_mu': '900.0'})
    line = refused(capsys, ['simulate', str(path), '--continuous', '--dt', '1e-3',
                            '--duration', '1.0', '--out', str(tmp_path / 'x.csv')],
                   'more than 5e+03 evaluations', 'too stiff', 'without --continuous')
    assert re.search(r'by t = [0-9.e-]+ s of 1 s', line), line


# ---------------------------------------------------------------------------------------
# Tracebacks and silent nonsense: angles, overflow, implausible physics.

def test_integrate_arc_refuses_a_step_that_is_not_finite() -> None:
    from unicycle_tracking.core.errors import ConfigError
    from unicycle_tracking.core.kinematics import integrate_arc

    with pytest.raises(ConfigError, match='not finite'):
        integrate_arc(0.0, 0.0, 0.0, 1.0, 1e308, 1e9)  # omega·dt overflows to inf
    with pytest.raises(ValueError):  # still a ValueError for callers that catch one
        integrate_arc(0.0, 0.0, float('inf'), 1.0, 0.0, 0.01)
    # 1e308 rad/s over 0.01 s is finite: a (meaningless but defined) turn, no domain error.
    x, y, theta = integrate_arc(0.0, 0.0, 0.0, 1.0, 1e308, 0.01)
    assert theta == 1e306 and abs(x) < 1e-300 and abs(y) < 1e-300


def test_a_heading_of_1e20_is_wrapped_and_tracks_like_its_angle(
        tmp_path: Path) -> None:
    import math

    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.pure import simulate_sampled

    wrapped = math.remainder(1e20, 2 * math.pi)  # the same heading, in (-pi, pi]
    hostile = load_scenario(scenario_file(tmp_path, {'theta': '1.0e20'}, name='a.yaml'))
    plain = load_scenario(scenario_file(tmp_path, {'theta': repr(wrapped)}, name='b.yaml'))
    assert hostile.start.theta == pytest.approx(wrapped, abs=1e-12)
    runs = [simulate_sampled(s.profile, s.gains, s.start, dt=s.dt, duration=s.duration)
            for s in (hostile, plain)]
    # The paper's Test 1 converges: 20 s later the error is millimetres, as for the plain angle.
    assert runs[0].e_norm[-1] < 0.01
    assert runs[0].e_norm[-1] == pytest.approx(runs[1].e_norm[-1], abs=1e-9)


@pytest.mark.parametrize('key, value, needle', [
    ('k_e', '1.0e308', 'a gain above 1e3 1/s'),
    ('k_mu', '1.0e308', 'a gain above 1e3 1/s'),
    ('v', '1.0e308', 'faster than 100 m/s'),
    ('omega', '1.0e308', 'faster than 100 rad/s'),
    ('x', '1.0e300', 'an odom frame is local'),
])
def test_implausible_values_are_refused_with_the_reason(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, value: str,
        needle: str) -> None:
    path = scenario_file(tmp_path, {key: value})
    line = refused(capsys, ['simulate', str(path), '--out', str(tmp_path / 'x.csv')], needle)
    assert 'is outside [' in line
    assert not (tmp_path / 'x.csv').exists()


def test_every_plausibility_limit_in_the_schema_has_its_reason() -> None:
    from unicycle_tracking.core.params.schema import PARAMETERS

    limited = [spec for name, spec in PARAMETERS.items()
               if name.startswith(('gains.', 'envelope.v_r', 'envelope.omega'))
               or name in ('profile.v', 'profile.omega', 'profile.period')
               or name.endswith(('.sin_frequency', '.sin_amplitude', '.constant', '.rational_a'))]
    assert len(limited) >= 20
    for spec in limited:
        if spec.type in ('double', 'double_array'):
            assert spec.reason and spec.high < float('inf'), spec.name


def _terms_scenario(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'terms.yaml'
    path.write_text('/**:\n  ros__parameters:\n    scenario: terms\n    dt: 0.01\n'
                    '    duration: 10.0\n    profile:\n' + body, encoding='utf-8')
    return path


def test_a_sinusoid_of_frequency_1e300_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _terms_scenario(tmp_path, '      type: terms\n      v_r:\n        constant: 1.0\n'
                           '        sin_amplitude: [0.1]\n        sin_frequency: [1.0e300]\n')
    refused(capsys, ['bounds', str(path)], 'sin_frequency: 1e+300 is outside',
            'neither sampled nor tracked')


@pytest.mark.parametrize('period, needle', [
    ('1.0e-9', 'profile.period: 1e-09 is outside'),
    # 2π·2 m / 0.01 s: the x half-width alone is covered at about 1.3e3 m/s.
    ('1.0e-2', 'the reference reaches v_r = '),
])
def test_a_figure_eight_faster_than_a_robot_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], period: str, needle: str) -> None:
    path = _terms_scenario(tmp_path, f'      type: figure_eight\n      period: {period}\n')
    line = refused(capsys, ['bounds', str(path)], needle)
    if 'reaches' in line:
        speed = float(re.search(r'v_r = ([0-9.e+]+) m/s', line).group(1))
        assert speed > 2 * 3.14159 * 2.0 / 0.01  # at least the x swing, a = 2 m per period


# ---------------------------------------------------------------------------------------
# Small CLI items.

def _compare_gains(capsys: pytest.CaptureFixture[str], *gains: str) -> dict[str, object]:
    import json

    argv = ['compare', 'straight_test1', '--duration', '0.5', '--json']
    for text in gains:
        argv += ['--gains', text]
    assert main(argv) == 0, capsys.readouterr().err
    data = json.loads(capsys.readouterr().out)
    return {law: run['gains'] for law, run in data['laws'].items()}


def test_repeated_gains_are_merged(capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.core.law.registry import matched_gains
    from unicycle_tracking.core.params.scenario import load_scenario

    sc = load_scenario('straight_test1', duration=0.5)
    matched = matched_gains(sc.gains, sc.envelope)
    gains = _compare_gains(capsys, 'kanayama:k_x=0.8', 'linear_cascade:c1=1.2')
    assert gains['kanayama'] == {'k_x': 0.8, 'k_y': matched['kanayama'].k_y,
                                 'k_theta': matched['kanayama'].k_theta}
    assert gains['linear_cascade']['c1'] == 1.2
    assert gains['linear_cascade']['c2'] == matched['linear_cascade'].c2


@pytest.mark.parametrize('gains', [('kanayama:k_x=0.8,k_x=0.9',),
                                   ('kanayama:k_x=0.8', 'kanayama:k_x=0.9')])
def test_a_gain_given_twice_is_refused(capsys: pytest.CaptureFixture[str],
                                       gains: tuple[str, ...]) -> None:
    argv = ['compare', 'straight_test1', '--duration', '0.5']
    for text in gains:
        argv += ['--gains', text]
    refused(capsys, argv, 'kanayama: gain k_x is given twice (0.8 and 0.9)')


def test_gains_numbers_read_as_in_the_scenario_files(
        capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.core.paramfile import ros_scalar

    assert ros_scalar('0x10') == 16 and ros_scalar('1_0') == '1_0'  # what files mean
    assert _compare_gains(capsys, 'kanayama:k_x=0x10')['kanayama']['k_x'] == 16.0
    refused(capsys, ['compare', 'straight_test1', '--gains', 'kanayama:k_x=1_0'],
            "gain k_x = '1_0' is not a number")
    refused(capsys, ['compare', 'straight_test1', '--gains', 'kanayama:k_x=1e308'],
            '--gains kanayama: gains.k_x: 1e+308 is outside [0, 1000]')


@pytest.mark.parametrize('flag, value', [('--k-e', '0'), ('--k-mu', '-1'), ('--k-e', 'nan'),
                                         ('--k-e', '1e308')])
def test_a_bad_gain_flag_names_the_flag_not_a_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str) -> None:
    for argv in (['run', 'straight_test1', '--no-record', flag, value],
                 ['inspect', str(tmp_path), flag, value]):
        line = refused(capsys, argv, f'{flag} must be > 0 and at most 1000')
        assert '.yaml' not in line and 'run.json' not in line


def test_compare_bag_dir_without_stack_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refused(capsys, ['compare', 'straight_test1', '--bag-dir', str(tmp_path / 'bags')],
            '--bag-dir is for the bags of --stack')
    assert not (tmp_path / 'bags').exists()


@pytest.mark.parametrize('command', [['inspect'], ['bag', 'repair']])
def test_an_empty_bag_argument_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        command: list[str]) -> None:
    monkeypatch.chdir(tmp_path)  # '' would otherwise be the current folder
    (tmp_path / 'x_0.mcap').write_bytes(b'')
    refused(capsys, [*command, ''], 'BAG is empty')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['x_0.mcap']


def test_an_unknown_schema_encoding_is_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = small_bag(tmp_path / 'enc', 5, finished=True)
    data = source.read_bytes()
    assert data.count(b'ros2msg') >= 1
    source.write_bytes(data.replace(b'ros2msg', b'unknown'))  # the same length
    refused(capsys, ['inspect', str(tmp_path / 'enc'), '--k-e', '0.5', '--k-mu', '3.3'],
            "the schema of /clock (rosgraph_msgs/msg/Clock) is encoded as 'unknown'",
            'ros2msg or ros2idl')


def test_a_one_sample_bag_is_inspected_with_a_warning(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    from rosbags.highlevel import AnyReader

    from unicycle_tracking.bag import BagWriter
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.pure import simulate_sampled

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    try:
        import test_inspect as helpers
    finally:
        sys.path.pop(0)
    sc = load_scenario(helpers.SCENARIO, duration=0.05)
    run = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    full = helpers.write_sim_bag(tmp_path / 'full', run)
    seen: set[str] = set()
    with AnyReader([full], default_typestore=helpers.TS) as reader, \
            BagWriter(tmp_path / 'one') as out:
        for connection in reader.connections:
            out.add_topic(connection.topic, connection.msgtype)
        for connection, stamp, raw in reader.messages():
            if connection.topic not in seen:  # the first message of each topic only
                seen.add(connection.topic)
                out.write(connection.topic, stamp, raw)
    assert main(['inspect', str(tmp_path / 'one'), '--scenario', helpers.SCENARIO]) == 0
    captured = capsys.readouterr()
    assert 'samples 1,' in captured.out
    assert 'only 1 tracking sample' in captured.out + captured.err


def test_help_says_which_outputs_overwrite(capsys: pytest.CaptureFixture[str]) -> None:
    for command, flags in (('simulate', ['--out']), ('compare', ['--csv', '--plots']),
                           ('inspect', ['--csv', '--plots'])):
        with pytest.raises(SystemExit):
            main([command, '--help'])
        text = ' '.join(capsys.readouterr().out.split())
        for flag in flags:
            start = text.index(f'{flag} ', text.index('options:'))
            following = text[start:start + 200]
            assert 'overwrit' in following, (command, flag, following)


@pytest.mark.timeout(30)
@pytest.mark.parametrize('content, needle', [
    ('/dev/zero', 'run.json: is a device'),
    ('[' * 100_000 + ']' * 100_000, 'cannot read run.json: nested too deep'),
])
def test_a_hostile_run_json_beside_a_bag_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, needle: str) -> None:
    import os

    small_bag(tmp_path / 'bag', 5, finished=True)
    logs = tmp_path / 'bag.logs'
    logs.mkdir()
    if content.startswith('/dev/'):
        os.symlink(content, logs / 'run.json')
    else:
        (logs / 'run.json').write_text(content, encoding='utf-8')
    refused(capsys, ['inspect', str(tmp_path / 'bag')], needle)
