"""The board: the controller on a target under QEMU (PIL), the flight image in the loop
(HIL, semihosting and the UART), the serial link's host end, its telemetry and the live
parameters of a real board."""
