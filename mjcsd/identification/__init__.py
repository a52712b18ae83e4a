"""Identification of a craft's airframe from its flight logs, and open-loop replay of logs through a model.

`signals` (one flight as plain arrays in SI units, filters), `regression` (least squares with
autocorrelation-consistent standard errors; numpy only), `airframe` (thrust coefficient, motor
model, control effectiveness, their validation on held-out flights) and `replay` (the MuJoCo
model's instantaneous forces and torques at each logged state, against what the log measured);
`run` (one identification: identify, validate, replay -> `IdentificationRun`) and `report` (its
numbers, Markdown and figures, written to a folder).  Nothing here imports a study or the command
line.
"""
