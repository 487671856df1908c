"""Running the project's work on a Ray cluster (evaluation episodes, depth-export worlds, training actors) with the
same results as one machine. Ray is the ``ray`` extra: nothing here is imported unless a ``--ray`` or ``--actors``
option asks for it."""
