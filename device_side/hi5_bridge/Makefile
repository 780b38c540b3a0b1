# Hi5 bridge (C#, .NET Framework 4.x / Mono; no packages beyond mscorlib and System).
#   make            build/hi5-bridge.exe with the simulated motor (runs anywhere: mono build/hi5-bridge.exe)
#   make vendor-check   compile the vendor binding against stub/Hi5SdkStub.cs (what CI does)
#   make sdk HI5_SDK_DLL=path/to/the/vendor.dll   the lab build with the real SDK binding
MCS ?= mcs
SRC = src/Json.cs src/Protocol.cs src/Motor.cs src/Clock.cs src/Bridge.cs src/Program.cs
CSFLAGS = -nologo -warnaserror+ -langversion:6 -optimize+

.PHONY: all vendor-check sdk clean
all: build/hi5-bridge.exe

build/hi5-bridge.exe: $(SRC)
	@mkdir -p build
	$(MCS) $(CSFLAGS) -out:$@ $(SRC)

build/stub/Hi5SdkStub.dll: stub/Hi5SdkStub.cs
	@mkdir -p build/stub
	$(MCS) $(CSFLAGS) -target:library -out:$@ $<

vendor-check: build/stub/hi5-bridge-sdk-stub.exe
build/stub/hi5-bridge-sdk-stub.exe: $(SRC) src/Vendor/Hi5SdkMotor.cs build/stub/Hi5SdkStub.dll
	$(MCS) $(CSFLAGS) -define:HI5_SDK -r:build/stub/Hi5SdkStub.dll -out:$@ $(SRC) src/Vendor/Hi5SdkMotor.cs

sdk: $(SRC) src/Vendor/Hi5SdkMotor.cs
	@test -n "$(HI5_SDK_DLL)" || (echo "set HI5_SDK_DLL to the vendor SDK assembly" && false)
	@mkdir -p build/sdk
	$(MCS) $(CSFLAGS) -define:HI5_SDK -r:$(HI5_SDK_DLL) -out:build/sdk/hi5-bridge.exe $(SRC) src/Vendor/Hi5SdkMotor.cs

clean:
	rm -rf build
