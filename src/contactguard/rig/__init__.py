"""The rig simulator: rod mechanics with contact, FBG model, camera renderer,
scenarios (the ``simulate`` stage's library). docs/rig.md describes it."""

# The config module imports every section model; loading it first lets
# ``contactguard.rig.config`` be imported on its own (as a spawned worker
# does when it unpickles its task) without a cycle.
import contactguard.config  # noqa: F401
