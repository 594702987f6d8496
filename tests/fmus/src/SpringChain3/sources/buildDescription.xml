<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <!-- ThreeMassOscillator.c and the common sources are copied in by tests/faulty.py's build -->
  <BuildConfiguration modelIdentifier="SpringChain3">
    <SourceFileSet language="C99">
      <SourceFile name="ThreeMassOscillator.c"/>
      <SourceFile name="fmi3common.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
