"""The exceptions comcal raises.

Every refusal of a value names it: ``ScenarioError.field`` is the scenario
key (``truth.dt_s``, ``duration_s``) or the keyword argument (``runs``,
``probe_s``) and ``ScenarioError.allowed`` the range it must lie in.
"""


class ComcalError(Exception):
    """Anything comcal refused or could not do."""


class ScenarioError(ComcalError, ValueError):
    """A scenario, a key of it or an argument is out of range.

    Attributes: ``field`` (the key or argument, or None when the refusal
    names none), ``allowed`` (the range it must lie in, or None), ``got``
    (the value found, when it helps to see it).
    """

    field = None
    allowed = None
    got = None


class RunFailed(ComcalError):
    """The run produced no estimate comcal can report.

    Attributes: ``status`` (``config_refused``, ``no_estimate``,
    ``truth_non_finite``), ``reason``, ``exit_code`` (the CLI's), and
    ``summary`` (the run's summary dict, whose estimate is not one).
    """

    def __init__(self, message, status=None, reason=None, exit_code=None, summary=None):
        super().__init__(message)
        self.status = status
        self.reason = reason
        self.exit_code = exit_code
        self.summary = summary


class NoStatistics(ComcalError):
    """None of a Monte Carlo campaign's runs produced a valid estimate.

    ``stats`` holds the counts (``runs``, ``runs_failed``,
    ``failed_by_status``, ``failed_runs``).
    """

    def __init__(self, message, stats=None):
        super().__init__(message)
        self.stats = stats


class MergeError(ComcalError):
    """Shards that do not make one campaign (``comcal montecarlo-merge``'s
    refusals: another build, scenario or campaign seed, a forged seed, a
    duplicate, a gap)."""


class TelemetryError(ComcalError, ValueError):
    """A telemetry CSV that does not follow docs/telemetry-format.md (the
    message names the line, column and unit)."""


class ReplayMismatch(ComcalError):
    """A telemetry log that does not verify (``comcal replay`` exits 3).

    ``report`` is the replay's dict (its summary covers the intact part
    only), or None when nothing could be replayed.
    """

    def __init__(self, message, report=None):
        super().__init__(message)
        self.report = report
