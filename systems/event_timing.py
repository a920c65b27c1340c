"""When the acquisition's systems read their inputs and when they write their state.

The image synthesizer renders the live image in an unrestricted update at each of its ticks.  Drake
runs every unrestricted update due at one time before the discrete updates due then, and each
unrestricted update reads the state as it was before any of them.  A system that needs the image of
its own tick and also keeps abstract state (values that only an unrestricted update may write) works
in two steps per tick:

- sample: a discrete update at the tick copies the inputs that the plant's update at the same time
  changes (measured pose, contact force, flags) into a small discrete state group;
- commit: an unrestricted update :data:`COMMIT_DELAY_S` later reads that sample and the inputs that
  change only at ticks (the live image and its reward, other systems' results), and writes the
  system's new abstract state as a new value.

No other event falls between the two (the delay is far below every period), so the commit acts on
exactly what the tick saw, and the systems it feeds see its new state from their next tick on.
"""

COMMIT_DELAY_S = 1e-9
"""Delay of a commit after its sample, s."""
