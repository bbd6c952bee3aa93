"""Command-line programs of uav-warp (console scripts ``uav-warp-*``; ``tools/*.py`` run the same ``main``s).

Each module parses options into library calls: :mod:`.train` (:mod:`rl.training`), :mod:`.play`
(:mod:`rl.evaluate`), :mod:`.pick_checkpoint`, :mod:`.tables` (:mod:`rl.tables`), :mod:`.benchmark`
(:mod:`tasks.benchmark`) and :mod:`.export_usd` (:mod:`uav_warp.usd`). A bad option exits with status 2 and one
line naming it.
"""
