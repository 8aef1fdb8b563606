<?xml version="1.0"?>
<!--
  forcegate: Ethernet config for a KR C4 / KR C5 (RSI 3.x - 5.x). UDP only (no PROTOCOL,
  PROTCOLLENGTH or UNIT on these versions).
  Copy to C:\KRC\ROBOTER\Config\User\Common\SensorInterface and reference it from the
  ETHERNET object (ConfigFile) of the signal-flow context (.rsi / .rsix), see ../krl/README.md.
  forcegate reads this very file (option rsi-config of serve and mock-krc).
  SEND = robot -> PC, RECEIVE = PC -> robot (the robot's point of view).
-->
<ROOT>
  <CONFIG>
    <!-- IP address of the cell PC running forcegate: set to the cell PC's address on the
         RSI sensor network (not 192.168.0.x, not overlapping another KLI subnet). -->
    <IP_NUMBER>127.0.0.1</IP_NUMBER>
    <!-- UDP port forcegate listens on. -->
    <PORT>49152</PORT>
    <!-- Value forcegate writes into <Sen Type="...">. -->
    <SENTYPE>ImFree</SENTYPE>
    <!-- FALSE: the robot expects one reply per telegram. -->
    <ONLYSEND>FALSE</ONLYSEND>
  </CONFIG>
  <SEND>
    <ELEMENTS>
      <!-- <RIst X Y Z A B C/>: actual Cartesian pose (mm, deg). -->
      <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" />
      <!-- <RSol X Y Z A B C/>: programmed (setpoint) Cartesian pose (mm, deg). -->
      <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" />
      <!-- <AIPos A1..A6/>: actual axis angles (deg). -->
      <ELEMENT TAG="DEF_AIPos" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" />
      <!-- <ASPos A1..A6/>: setpoint axis angles (deg). -->
      <ELEMENT TAG="DEF_ASPos" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" />
      <!-- <Delay D/>: number of late replies counted by the robot. -->
      <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" HOLDON="1" />
      <!-- <Tech C11..C110/>: technology parameters of function generator 1, written by KRL
           (RSIPI, citing the RSI 3.3 manual: Tech.C1m = $TECHPAR_C[1,m]; not hardware-verified).
           forcegate reads C11 = the law's run-time setpoint when the gateway sets
                                 control.setpoint_source = "Tech.C11"; its unit is the LAW's:
                                   damping               Xdot_d, velocity along n (mm/s), |C11| <= control.limits.max_rate
                                   stiffness, impedance  X_d, position along n (mm),        |C11| <= control.limits.max_correction
                                   explicit_p/explicit_i F_d, pressing force (N),           |C11| <= control.limits.max_force
                                   none                  not used
                                 (damping: 15 is 15 mm/s, pressing d*15 = 75 N with d = 5, not 15 N).
                                 A value outside the range is refused for that cycle (the last valid
                                 one is held, counted). forcegate check-config prints the line
                                 "setpoint_source Tech.C11 -> ..." for your config.
                           C12 = force law on (1) / off (0) when the gateway sets control.enable_source = "Tech.C12" (off holds the correction); C13..C110 unused. -->
      <ELEMENT TAG="DEF_Tech.C1" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" />
    </ELEMENTS>
  </SEND>
  <RECEIVE>
    <ELEMENTS>
      <!-- <RKorr X Y Z A B C/>: Cartesian correction (mm, deg) from forcegate; ETHERNET
           outputs 1..6, wired to POSCORR inputs in the context.
           HOLDON 1 suits RSI_ON(#ABSOLUTE); use HOLDON 0 with #RELATIVE. -->
      <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1" />
      <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="1" />
      <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="1" />
      <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="1" />
      <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="1" />
      <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="1" />
      <!-- <EStr>text</EStr>: status/error message from forcegate. -->
      <ELEMENT TAG="DEF_EStr" TYPE="STRING" INDX="INTERNAL" HOLDON="1" />
      <!-- <Stop>0|1</Stop>: ETHERNET output 7 wired to a STOP object (e.g. Mode 4 ExitMoveCorr);
           1 ends the correction. Remove if the context has no STOP object. -->
      <ELEMENT TAG="Stop" TYPE="BOOL" INDX="7" HOLDON="0" />
    </ELEMENTS>
  </RECEIVE>
</ROOT>
