"""The five hosts: what each process of a run holds, its part of one quantum, and its loop.

One host per file, beside the process loop that drives it over channels (`run_*`):
  world.py       WorldHost       room, body, motors, encoders, sonar acoustics, light; the clock
  sonar.py       SonarHost       App. 3 firmware model + 3 Polaroid 6500s + UART TX; the sonar line
  locomotion.py  LocomotionHost  2 x 8255 + 2 x HCTL-1100 on the ISA bus
  light.py       LightHost       the ADC0808 on the ISA bus
  controller.py  ControllerHost  CMi586: COM2 16550, the ISA bus master, the thesis program
A host is transport-free: `wire.inproc` calls the hosts directly (tests), `wire.proc` puts each in
its own OS process with its loop. Both keep the same order of inputs, so both give the same bytes.

Per quantum [t0, t1) (the README's architecture section has the diagram):
  world      steps physics t0 -> t1 with the PWM/SIGN the locomotion board reported for the
             previous quantum, then hands the board the encoder counts of the quantum and answers
             the sonar board's pings and the light board's LDR queries at t1.
  sonar      when it has an event due, runs its firmware to t1 (pinging the world), and sends the
             quantum's frames to the controller (the bytes travel on the pty).
  controller feeds last quantum's frames to its UART, runs the kernel to t1 (every ISA cycle goes to
             the board that decodes it), and ends the quantum on every board with its status.
  boards     apply each cycle at its own time, run to t1 at the end, report (locomotion: PWM/SIGN
             and the controller's status, which rides on its end-of-quantum record).
"""
# Imported on first use, so that a process imports only its own host (python-can, numpy and
# pymunk are a large part of a process's start-up).
_WHERE = {"BusMaster": "wire.busmaster", "ControllerHost": "wire.hosts.controller",
          "LightHost": "wire.hosts.light", "LocomotionHost": "wire.hosts.locomotion",
          "SonarHost": "wire.hosts.sonar", "WorldHost": "wire.hosts.world"}
__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'wire.hosts' has no attribute {name!r}")
    import importlib
    return getattr(importlib.import_module(_WHERE[name]), name)
