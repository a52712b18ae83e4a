"""The flyaway study: why does a cut-blade craft fly away?  Section IV's flights on the twin,
with each path of the real flight controller from the vibration to the position switched on and
off (`config`), flown on the real chain (`run`), counted and tested (`analysis`), written with
its figures and a video of the worst flight (`study`)."""
