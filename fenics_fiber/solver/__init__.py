"""How equilibria are found and certified: continuation with its step control (continuation,
steps), the stability monitor (stability), implicit dynamics (dynamics) and the event hook
between converged steps (events)."""
