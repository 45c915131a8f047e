"""Long work as a generator of steps: it yields its progress, a fraction in [0, 1], between steps
and returns its result. A script runs it at once (run, with an optional progress callback); a
Blender operator runs it a few steps per timer event and can stop it between two (Esc), by closing
the generator."""

from __future__ import annotations


def run(steps, progress=None):
    """Drive `steps` to its end, calling progress(fraction) at each step; returns its result."""
    while True:
        try:
            fraction = next(steps)
        except StopIteration as end:
            return end.value
        if progress is not None:
            progress(fraction)


def part(steps, start: float, end: float):
    """`steps` as the share [start, end] of a longer run: yields its fractions mapped there, returns
    its result; closing this closes `steps`."""
    try:
        while True:
            try:
                fraction = next(steps)
            except StopIteration as done:
                return done.value
            yield start + (end - start) * fraction
    finally:
        steps.close()
