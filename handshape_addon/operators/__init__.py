from . import grasp, hand, preview

modules = (hand, grasp, preview)


def register():
    for m in modules:
        m.register()


def unregister():
    for m in reversed(modules):
        m.unregister()
