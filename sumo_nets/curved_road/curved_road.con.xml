<?xml version="1.0" encoding="UTF-8"?>
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="fwd_0" to="fwd_1" fromLane="0" toLane="0"/>
    <connection from="rev_1" to="rev_0" fromLane="0" toLane="0"/>
    <connection from="fwd_0" to="fwd_1" fromLane="1" toLane="1"/>
    <connection from="rev_1" to="rev_0" fromLane="1" toLane="1"/>
    <connection from="fwd_1" to="fwd_2" fromLane="0" toLane="0"/>
    <connection from="rev_2" to="rev_1" fromLane="0" toLane="0"/>
    <connection from="fwd_1" to="fwd_2" fromLane="1" toLane="1"/>
    <connection from="rev_2" to="rev_1" fromLane="1" toLane="1"/>
    <connection from="fwd_2" to="fwd_3" fromLane="0" toLane="0"/>
    <connection from="rev_3" to="rev_2" fromLane="0" toLane="0"/>
    <connection from="fwd_2" to="fwd_3" fromLane="1" toLane="1"/>
    <connection from="rev_3" to="rev_2" fromLane="1" toLane="1"/>
</connections>
