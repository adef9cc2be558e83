<?xml version="1.0" encoding="UTF-8"?>
<types xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/types_file.xsd">
    <type id="expressway" priority="12" numLanes="2" speed="25.0" width="3.5" oneway="true"/>
    <type id="ramp" priority="10" numLanes="1" speed="22.22" width="3.5" oneway="true"/>
</types>
