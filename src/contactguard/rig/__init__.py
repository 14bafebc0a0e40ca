"""The rig simulator: rod mechanics with contact, FBG model, camera renderer,
scenarios (the ``simulate`` stage's library). docs/rig.md describes it."""

