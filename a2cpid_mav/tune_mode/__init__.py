"""Tune mode (``a2cpid-mav run --mode tune``): A2CPID adapts the autopilot's own rate-loop gains in flight.

The flight controller keeps flying in whatever mode the pilot chose; the companion reads its rate
loops from PID_TUNING, runs A2CPID per axis on them and writes ATC_RAT_{RLL,PIT,YAW}_{P,I,D} in
bounded, echo-confirmed steps, and always restores the originals at the end. See docs/tune_mode.md.

Modules: :mod:`.rate_model` (PID_TUNING samples), :mod:`.tuner` (the rate-loop learner),
:mod:`.writer` (bounded writes), :mod:`.safety` (abort checks), :mod:`.restore` (backup and restore),
:mod:`.session` (the loop), :mod:`.cli` (the ``run --mode tune`` entry).
"""

from a2cpid_mav.tune_mode.session import TuneExit, TuneSession, TuneSummary

__all__ = ["TuneExit", "TuneSession", "TuneSummary"]
