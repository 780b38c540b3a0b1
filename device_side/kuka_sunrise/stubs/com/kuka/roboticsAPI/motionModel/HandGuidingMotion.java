package com.kuka.roboticsAPI.motionModel;

/** Stub [verify]: the hand-guiding motion (needs the enabling device at the flange). */
public class HandGuidingMotion implements IMotion {
}
