"""Dataset generation, training and export of the mode-schedule network (model §7).

`trainer.export` works with numpy alone; `trainer.model` needs torch. A citation "model §N"
in this package means section N of ``docs/model.md``.
"""
