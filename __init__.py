"""Head Take: edit captured head performances in Blender (import, warp, propagate, unwrap, capture).

Blender loads this package as an extension. Importing it is cheap: the Blender side is imported
only in register(), and heavy modules only when an operator runs.
"""


def register():
    from .addon import registry

    registry.register()


def unregister():
    from .addon import registry

    registry.unregister()
