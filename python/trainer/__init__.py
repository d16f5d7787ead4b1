"""Dataset generation, training and export of the mode-schedule network (SPEC §7).

`trainer.export` works with numpy alone; `trainer.model` needs torch.
"""
