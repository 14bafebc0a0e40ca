"""The online runner: sensor sources, the fast predictor, OSC out, sound
(docs/online.md)."""

