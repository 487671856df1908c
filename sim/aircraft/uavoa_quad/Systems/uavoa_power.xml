<?xml version="1.0"?>
<!--
  Electrical power and energy, every integration step.

  Momentum theory per rotor: P_i = T_i^1.5 / sqrt(2 rho A) / eta with rho = 1.225 kg/m^3,
  A = pi (0.127 m)^2 = 0.0506707 m^2 (10 inch propeller), eta = 0.5 (figure of merit x motor x ESC):
  1 / (sqrt(2 rho A) eta) = 5.676339 W / N^1.5.  Avionics (flight controller, companion computer,
  camera, radio) draw a constant 5 W, armed or not.  Hover (1.5 kg): 4 x 3.68 N -> ~165 W.

  Outputs: fcs/rotor-power-w, fcs/total-power-w (W), fcs/energy-wh (Wh since the last reset,
  trapezoidal integration of fcs/total-power-w).
-->
<system name="uavoa-power">
  <property value="5.0"> fcs/avionics-power-w </property>

  <channel name="power">
    <fcs_function name="fcs/rotor-power-w">
      <function>
        <product>
          <value> 5.676339 </value>
          <sum>
            <pow> <max> <value> 0.0 </value> <property> fcs/rotor0-thrust-n </property> </max> <value> 1.5 </value> </pow>
            <pow> <max> <value> 0.0 </value> <property> fcs/rotor1-thrust-n </property> </max> <value> 1.5 </value> </pow>
            <pow> <max> <value> 0.0 </value> <property> fcs/rotor2-thrust-n </property> </max> <value> 1.5 </value> </pow>
            <pow> <max> <value> 0.0 </value> <property> fcs/rotor3-thrust-n </property> </max> <value> 1.5 </value> </pow>
          </sum>
        </product>
      </function>
    </fcs_function>

    <summer name="fcs/total-power-w">
      <input> fcs/rotor-power-w </input>
      <input> fcs/avionics-power-w </input>
    </summer>

    <!-- W -> Wh: integrator with gain 1/3600 -->
    <integrator name="fcs/energy-wh">
      <input> fcs/total-power-w </input>
      <c1> 0.000277777777778 </c1>
    </integrator>
  </channel>
</system>
