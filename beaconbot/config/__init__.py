"""What a run is told (bottom layer): the scenario schema (`schema`), its loader with one
line per bad input (`load`), the registries of names (`names`: tasks, filters,
autopilots, associators, faults as "module:Class" entry points), the arena's constants
(`arena`) and the checkout's folders (`paths`). May import only `errors` (and the standard
library); every other layer may import it.
"""
