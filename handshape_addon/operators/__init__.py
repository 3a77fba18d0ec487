from . import grasp, hand

modules = (hand, grasp)


def register():
    for m in modules:
        m.register()


def unregister():
    for m in reversed(modules):
        m.unregister()
