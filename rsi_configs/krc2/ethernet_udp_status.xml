<?xml version="1.0"?>
<!--
  forcegate: KUKA.Ethernet RSI XML config for a KR C2 (RSI 2.x), UDP, with the status
  elements of [rsi.status] (outputs 8..11) for a robot program that branches on them
  (see ../krl/README.md "Status to the robot program" and ../krl/krc2_forcegate_status.src).
  Otherwise the same as ethernet_udp.xml.
  Copy to C:\KRC\ROBOTER\Init on the controller and pass its name to ST_ETHERNET
  (see ../krl/krc2_forcegate.src). forcegate reads this very file
  (option rsi-config of serve and mock-krc) so both sides agree on the telegram layout.
  SEND = robot -> PC, RECEIVE = PC -> robot (the robot's point of view).
-->
<ROOT>
  <CONFIG>
    <!-- IP address of the cell PC running forcegate: set to the cell PC's address.
         Do not use 192.0.1.x (reserved on KR C2; the controller no longer boots). -->
    <IP_NUMBER>127.0.0.1</IP_NUMBER>
    <!-- UDP port forcegate listens on. -->
    <PORT>49152</PORT>
    <!-- TCP or UDP (KR C2 only). -->
    <PROTOCOL>UDP</PROTOCOL>
    <!-- Value forcegate writes into <Sen Type="...">. -->
    <SENTYPE>ImFree</SENTYPE>
    <!-- (sic) Semantics not documented publicly; every known example uses Off. -->
    <PROTCOLLENGTH>Off</PROTCOLLENGTH>
    <!-- FALSE: the robot expects one reply per telegram. -->
    <ONLYSEND>FALSE</ONLYSEND>
  </CONFIG>
  <SEND>
    <ELEMENTS>
      <!-- <RIst X Y Z A B C/>: actual Cartesian pose (mm, deg). -->
      <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <RSol X Y Z A B C/>: programmed (setpoint) Cartesian pose (mm, deg). -->
      <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <AIPos A1..A6/>: actual axis angles (deg). -->
      <ELEMENT TAG="DEF_AIPos" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <ASPos A1..A6/>: setpoint axis angles (deg). -->
      <ELEMENT TAG="DEF_ASPos" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <Delay D/>: number of late replies counted by the robot. -->
      <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <Tech C11..C110/>: technology parameters of function generator 1, written by KRL.
           forcegate reads  C11 = the law's run-time setpoint when the gateway sets
                                  control.setpoint_source = "Tech.C11"; its unit is the LAW's:
                                    damping               Xdot_d, velocity along n (mm/s), |C11| <= control.limits.max_rate
                                    stiffness, impedance  X_d, position along n (mm),        |C11| <= control.limits.max_correction
                                    explicit_p/explicit_i F_d, pressing force (N),           |C11| <= control.limits.max_force
                                    none                  not used
                                  (damping: 15 is 15 mm/s, pressing d*15 = 75 N with d = 5, not 15 N).
                                  A value outside the range is refused for that cycle (the last valid
                                  one is held, counted). forcegate check-config prints the line
                                  "setpoint_source Tech.C11 -> ..." for your config.
                            C12 = force law on (1) / off (0) when the gateway sets control.enable_source = "Tech.C12" (off holds the correction); C13..C110 unused.
           Which KRL variable feeds them is not confirmed for KR C2 (RSIPI maps Tech.C1m to
           $TECHPAR_C[1,m] on RSI 3); check on the pendant before relying on it. -->
      <ELEMENT TAG="DEF_Tech.C1" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="1" UNIT="0" />
    </ELEMENTS>
  </SEND>
  <RECEIVE>
    <ELEMENTS>
      <!-- <RKorr X Y Z A B C/>: Cartesian correction (mm, deg) from forcegate; Ethernet
           object outputs 1..6, linked to the Cartesian correction object in KRL.
           HOLDON 1 suits the absolute correction mode (a late reply keeps the last offset);
           use HOLDON 0 with the relative mode. -->
      <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1" UNIT="1" />
      <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="1" UNIT="1" />
      <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="1" UNIT="1" />
      <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="1" UNIT="0" />
      <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="1" UNIT="0" />
      <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="1" UNIT="0" />
      <!-- <EStr>text</EStr>: status/error message from forcegate. -->
      <ELEMENT TAG="DEF_EStr" TYPE="STRING" INDX="INTERNAL" HOLDON="1" UNIT="0" />
      <!-- <Stop>0|1</Stop>: output 7; 1 asks the robot to leave sensor mode (optional:
           remove this line if nothing is linked to output 7). -->
      <ELEMENT TAG="Stop" TYPE="BOOL" INDX="7" HOLDON="0" UNIT="0" />
      <!-- <Fg Contact=".." Tol=".." Law=".." Code=".."/>: outputs 8..11, written every reply
           when the gateway config maps them ([rsi.status] in_contact = "Fg.Contact",
           in_tolerance = "Fg.Tol", law_active = "Fg.Law", stop_code = "Fg.Code").
           Contact 1 = in contact; Tol 1 = force within rsi.status.tolerance of the target;
           Law 1 = the force law is in charge; Code = stop reason (0 none, 1 sensor stale,
           2 force limit, 3 joint limit, 4 singularity, 5 kinematics, 6 model mismatch).
           HOLDON 1: a late reply keeps the last status. UNCONFIRMED on a real controller. -->
      <ELEMENT TAG="Fg.Contact" TYPE="BOOL" INDX="8" HOLDON="1" UNIT="0" />
      <ELEMENT TAG="Fg.Tol" TYPE="BOOL" INDX="9" HOLDON="1" UNIT="0" />
      <ELEMENT TAG="Fg.Law" TYPE="BOOL" INDX="10" HOLDON="1" UNIT="0" />
      <ELEMENT TAG="Fg.Code" TYPE="LONG" INDX="11" HOLDON="1" UNIT="0" />
    </ELEMENTS>
  </RECEIVE>
</ROOT>
