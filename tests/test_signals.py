"""The one mechanism for Ctrl-C, SIGTERM and SIGHUP (cosim/signals.py), and children that
end with their parent."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import psutil
import pytest

from pendulum3d.cosim import signals


def test_exit_codes_are_128_plus_the_signal_as_a_shell_reports_them():
    assert [signals.exit_code(s) for s in signals.STOP_SIGNALS] == [130, 143, 129]
    assert signals.reason_exit_code("aborted") == 130  # a second Ctrl-C
    assert signals.reason_exit_code("terminated") == 143
    assert signals.reason_exit_code("hangup") == 129
    assert signals.reason_exit_code("fmu_timeout") is None


def test_the_command_line_raises_terminated_and_restores_the_handlers():
    before = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    with pytest.raises(signals.Terminated) as stopped, signals.handled():
        signal.raise_signal(signal.SIGTERM)
    assert stopped.value.signum == signal.SIGTERM
    assert isinstance(stopped.value, KeyboardInterrupt)  # unwinds as Ctrl-C does
    assert signals.describe(signals.signal_of(stopped.value)) == "terminated (SIGTERM)"
    with pytest.raises(KeyboardInterrupt) as interrupted, signals.handled():
        signal.raise_signal(signal.SIGINT)
    assert signals.signal_of(interrupted.value) == signal.SIGINT
    assert {s: signal.getsignal(s) for s in signals.STOP_SIGNALS} == before


def test_an_ignored_sighup_stays_ignored():
    """As under ``nohup``: neither the command line nor the loop takes SIGHUP."""
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with signals.handled():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            flag = signals.StopFlag()
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            signal.raise_signal(signal.SIGHUP)
            assert not flag.requested
            signal.raise_signal(signal.SIGTERM)
            assert flag.requested and flag.reason == "terminated"
            flag.restore()
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_the_loop_flag_keeps_the_first_signal(hangup_by_default):
    flag = signals.StopFlag()
    try:
        assert flag.installed and not flag.requested
        signal.raise_signal(signal.SIGHUP)
        signal.raise_signal(signal.SIGINT)
        assert flag.requested and flag.signum == signal.SIGHUP
        assert (flag.reason, flag.describe()) == ("hangup", "hangup (SIGHUP)")
    finally:
        flag.restore()


def test_deferred_drops_ctrl_c_and_raises_sigterm_after_the_block():
    finished = []
    with signals.deferred():
        signal.raise_signal(signal.SIGINT)
        finished.append("files")
    assert finished == ["files"]
    with pytest.raises(signals.Terminated), signals.deferred():
        signal.raise_signal(signal.SIGTERM)
        finished.append("files again")  # the block still runs to its end
    assert finished == ["files", "files again"]


PARENT = textwrap.dedent(
    """
    import subprocess, sys, time
    child = (
        "import sys, time\\n"
        "from pendulum3d.cosim.signals import die_with_parent\\n"
        "if sys.argv[1] == 'yes':\\n"
        "    die_with_parent()\\n"
        "print('ready', flush=True)\\n"
        "time.sleep(600)\\n"
    )
    process = subprocess.Popen([sys.executable, "-c", child, sys.argv[1]], stdout=sys.stdout)
    time.sleep(600)
    """
)


@pytest.mark.parametrize("dies", [True, False])
def test_a_child_ends_with_its_sigkilled_parent_only_with_die_with_parent(processes, dies):
    """The control (no call) shows what the call changes: that child outlives its parent
    (the ``processes`` fixture ends it)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, "yes" if dies else "no"], stdout=subprocess.PIPE, text=True
    )
    assert parent.stdout.readline().strip() == "ready"
    (child,) = psutil.Process(parent.pid).children()
    parent.kill()
    parent.wait(timeout=30)
    if dies:
        assert psutil.wait_procs([child], timeout=30)[1] == []
    else:
        assert psutil.wait_procs([child], timeout=2)[1] == [child]
        assert child in processes.left()
